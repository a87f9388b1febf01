"""Why a solve stopped at its iteration cap: the last iterate's violation, KKT residual and the
constraint with the largest normalised value."""

from __future__ import annotations

import numpy as np

from .options import SolverOptions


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


def iteration_cap_reason(post: dict, constraint_names, joint_names, opts: SolverOptions) -> str:
    """The reason of a MAX_ITERATIONS stop, from the post-processed last iterate (``post`` holds
    max_violation, stationarity, complementarity, node_margins, jerk_margins, terminal_residual)."""
    cap = f"{opts.ip_max_iterations} interior-point iterations" if opts.method == "ip" else f"{opts.max_outer} outer iterations"
    viol = float(post["max_violation"])
    kkt = max(float(post["stationarity"]), float(post["complementarity"]))
    value, name = largest_constraint(post["node_margins"], post["jerk_margins"], post["terminal_residual"], constraint_names, joint_names)
    return (
        f"limit {cap}; last iterate: violation {viol:.2e} (tol_feas {opts.tol_feas:g}), KKT {kkt:.2e} "
        f"(tol_kkt {opts.tol_kkt:g}), largest constraint {name} = {value:+.2e}"
    )


def infeasible_start_reason(which: str, max_constraint: float, margin: float) -> str:
    """The reason of an INFEASIBLE stop before the first iteration: the default initial guess
    found no slow motion that meets the constraints; ``which``: the name of its largest
    normalised constraint, ``max_constraint``: its value, ``margin``: ``opts.init_margin``."""
    return (
        f"no slow rest-to-rest motion meets the constraints: the largest normalised constraint ({which}) "
        f"stays at {float(max_constraint):+.3g} > -{margin} even at t_e = 200 s; "
        f"a cup that slips or tips at rest, or a torque limit below the static load, does this"
    )


def final_status(status: int, post: dict, constraint_names, joint_names, opts: SolverOptions, reason: str = "") -> tuple[int, str]:
    """(status, reason) a solve reports from its loop's ``status`` and the post-processed last
    iterate ``post`` (as ``iteration_cap_reason``): a CONVERGED flag with the violation above
    ``tol_feas`` becomes MAX_ITERATIONS (never success with a constraint violated), and every
    stop at the cap says why, after ``reason`` (what was said before, e.g. of the start)."""
    from .status import Status

    status = int(status)
    if status == int(Status.CONVERGED) and float(post["max_violation"]) > opts.tol_feas:
        status, reason = int(Status.MAX_ITERATIONS), "converged flag overridden: violation above tol_feas"
    if status == int(Status.MAX_ITERATIONS):
        detail = iteration_cap_reason(post, constraint_names, joint_names, opts)
        reason = f"{reason}; {detail}" if reason else detail
    return status, reason


__all__ = ["final_status", "infeasible_start_reason", "iteration_cap_reason", "largest_constraint"]
