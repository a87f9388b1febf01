"""Why a solve stopped: at its iteration cap (the last iterate's violation, KKT residual and the
constraint with the largest normalised value), or before its first iteration, without a start
(the certificate of infeasibility, or the row that blocks the default start)."""

from __future__ import annotations

import numpy as np

from .options import SolverOptions
from .status import Status, final_status


def largest_constraint(node_margins, jerk_margins, terminal_residual, constraint_names, joint_names) -> tuple[float, str]:
    """(value, name) of the largest normalised constraint of an iterate: a node constraint
    [N+1, m] (``<group>:<joint or cup> at node i``), a jerk limit [N, 2d] (``jerk+:<joint> on
    interval i``) or a goal residual |.| [3d] (``goal q:<joint>``, ``goal qd:...``, ``goal qdd:...``);
    d is the number of joints, or 1 (the path parameter) for path following."""
    node, jerk, term = np.asarray(node_margins), np.asarray(jerk_margins), np.abs(np.asarray(terminal_residual))
    d = jerk.shape[-1] // 2 if jerk.size else max(len(term) // 3, 1)
    dof = list(joint_names) if len(joint_names) == d else ["path"] * d
    found = []
    if node.size:
        i, r = np.unravel_index(int(np.nanargmax(node)), node.shape)
        found.append((float(node[i, r]), f"{constraint_names[r] if r < len(constraint_names) else f'row {r}'} at node {i}"))
    if jerk.size:
        i, r = np.unravel_index(int(np.nanargmax(jerk)), jerk.shape)
        found.append((float(jerk[i, r]), f"jerk{'+' if r < d else '-'}:{dof[r % d]} on interval {i}"))
    if term.size:
        r = int(np.nanargmax(term))
        found.append((float(term[r]), f"goal {('q', 'qd', 'qdd')[min(r // d, 2)]}:{dof[r % d]}"))
    if not found:
        return float("nan"), "none"
    return max(found, key=lambda f: -np.inf if np.isnan(f[0]) else f[0])


def iteration_cap_reason(post: dict, constraint_names, joint_names, opts: SolverOptions, iterations=None) -> str:
    """The reason of a MAX_ITERATIONS stop, from the post-processed last iterate (``post`` holds
    max_violation, stationarity, complementarity, node_margins, jerk_margins, terminal_residual).
    ``iterations``: the iterations run, where known; an interior point that stopped before its
    limit found no acceptable step even at its largest damping, and the reason says so."""
    cap = f"{opts.ip.max_iterations} interior-point iterations" if opts.method == "ip" else f"{opts.al.max_outer} outer iterations"
    viol = float(post["max_violation"])
    kkt = max(float(post["stationarity"]), float(post["complementarity"]))
    value, name = largest_constraint(post["node_margins"], post["jerk_margins"], post["terminal_residual"], constraint_names, joint_names)
    stop = f"limit {cap}"
    if opts.method == "ip" and iterations is not None and int(iterations) < opts.ip.max_iterations:
        stop = (f"stopped after {int(iterations)} of at most {cap}: no step was accepted even at the largest "
                f"damping (a point where the line search makes no progress, not an optimum)")
    return (
        f"{stop}; last iterate: violation {viol:.2e} (tol_feas {opts.tol_feas:g}), KKT {kkt:.2e} "
        f"(tol_kkt {opts.tol_kkt:g}), largest constraint {name} = {value:+.2e}"
    )


def start_failure(constraint_names, check, opts: SolverOptions) -> str:
    """The reason where the default initial guess found no start (``check``: the host copy of
    ``feasibility.StartCheck``; its ``no_start_status`` is the status): the certificate of
    ``feasibility.py`` (a row > 0 at the start or goal, which are fixed at rest), naming that
    row; otherwise (no interior start along the default path, not a proof of infeasibility) the
    blocking row."""

    def row_name(r) -> str:
        r = int(r)
        return constraint_names[r] if 0 <= r < len(constraint_names) else "jerk"

    v = check.verdict
    if int(check.no_start_status()) == int(Status.INFEASIBLE):
        where = "start" if int(v.certificate_node) == 0 else "goal"
        return (
            f"infeasible (certified): at the {where}, held at rest by the problem, {row_name(v.certificate_row)} = "
            f"{float(v.certificate):+.3g} > 0; no motion changes it, so every trajectory violates a constraint by at "
            f"least {float(v.certificate):.3g} (a cup that slips or tips at rest, or a torque limit below the static load)"
        )
    if float(v.worst_rest) >= 0.0:
        return (
            f"no strictly feasible start: the default path q0 -> qe held at rest violates {row_name(v.worst_rest_row)} "
            f"at node {int(v.worst_rest_node)} ({float(v.worst_rest):+.3g}); start and goal meet every constraint, "
            f"so another path may be feasible (not a certificate of infeasibility)"
        )
    return (
        f"no strictly feasible start: the default path meets every constraint at rest, but run in up to 200 s its largest "
        f"constraint ({row_name(check.worst_row)}) stays at {float(check.max_constraint):+.3g} above its start margin "
        f"(init_margin {opts.init_margin:g}, init_margin_fraction {opts.init_margin_fraction:g}); not a certificate of infeasibility"
    )


def final_reason(loop_status: int, status: int, post: dict, constraint_names, joint_names, opts: SolverOptions,
                 reason: str = "", started: bool = True, iterations=None) -> str:
    """The reason a solve reports with ``status`` (``status.final_status`` of its loop's
    ``loop_status`` and the post-processed last iterate ``post``, as ``iteration_cap_reason``
    reads it): a CONVERGED flag overridden says so, and every stop at the cap says why, after
    ``reason`` (what was said before, e.g. of the start); ``started`` False: no start was found
    (``start_failure`` gave ``reason``); ``iterations``: as ``iteration_cap_reason``."""
    if int(status) != int(loop_status) and int(loop_status) == int(Status.CONVERGED):
        reason = "converged flag overridden: violation above tol_feas"
    if int(status) == int(Status.MAX_ITERATIONS) and started:
        detail = iteration_cap_reason(post, constraint_names, joint_names, opts, iterations)
        reason = f"{reason}; {detail}" if reason else detail
    return reason


def report(loop_status, post: dict, constraint_names, joint_names, opts: SolverOptions, reason: str = "",
           started: bool = True, iterations=None) -> tuple[int, str]:
    """(status, reason) of a solve on the host: ``status.final_status`` and ``final_reason``."""
    status = int(final_status(loop_status, post["max_violation"], opts))
    return status, final_reason(int(loop_status), status, post, constraint_names, joint_names, opts, reason, started,
                                iterations)


FALLBACK = "the warm start is not strictly feasible here (not even slowed down): solved from the default initial guess"
"""The note of a solve that fell back from its warm start to the default start (``start.fallback``)."""


def exact_retry_note(first_iterations: int, converged: bool) -> str:
    """The note of a solve that ran again with the Newton-Euler curvature at every node
    (``InteriorPointOptions.exact_retry``)."""
    first = (f"the first attempt, with the Newton-Euler curvature at part of the nodes "
             f"(ip.hessian_nodes), stopped after {first_iterations} iterations without converging")
    if converged:
        return f"converged on a second attempt with the curvature at every node ({first}; both counted)"
    return f"{first}; a second attempt with the curvature at every node did not converge either (its last iterate is reported)"


def with_note(reason: str, note: str) -> str:
    """``reason`` followed by ``note``."""
    return f"{reason}; {note}" if reason else note


__all__ = ["FALLBACK", "exact_retry_note", "final_reason", "iteration_cap_reason", "largest_constraint", "report", "start_failure", "with_note"]
