"""``jaxwaiter.solve(..., dynamics=Nonlinear(...))``: the host solve with general stage dynamics.

The interior point (``ip.py``) takes a ``dynamics.Nonlinear`` step with extra states after t_e
(``dynamics.py``). This module gives it the front end of ``solve.py``: the start (the rigid
warm start or the default guess, its controls and final time rolled out through f, so the
extra states start consistent; slowed down where that is not strictly inside every row, as
``ip.interior_start_constraints``), the iterations as compiled programs (cached in memory: the
step function is part of the program), the post-processing (the rigid trajectory, torques and
margins of ``postprocess.postprocess`` plus the extra rows, the violation of every row and the KKT
residual of the problem with the stage dynamics, ``ip.stage_costates``) and an honest status:
CONVERGED only with the KKT residual <= ``tol_kkt`` and every row, the extra states' included,
<= ``tol_feas``.

Only the interior point (``method = 'ip'``) runs stage dynamics; the augmented Lagrangian, the
polish and the sensitivities through the optimality conditions (``functional.solve_jax``) take
the problem's own triple integrator only and are refused here with an error.
"""

from __future__ import annotations

import time

import jax
import jax.numpy as jnp
import numpy as np

from .. import progress
from ..errors import JaxwaiterError
from ..problem import constraint_names, n_dof, start_state
from ..scenario.scenario import Scenario
from . import dynamics as stage_dynamics
from .driver import host_loop
from .ip import (
    _derivatives,
    interior_start_constraints,
    ip_iterations,
    ip_result,
    ip_start,
    stage_constraints,
    stage_costates,
)
from .kkt import constraints, violation
from .options import SolverOptions
from .postprocess import postprocess
from .programs import cached, program_options
from .reason import report
from .solution import Solution
from .start import compiled_default_start
from .status import Status, stopped_at_start
from .types import Multipliers, SolverState


def check_supported(opts: SolverOptions, dyn) -> None:
    """A clear error where the options ask for what nonlinear stage dynamics do not support."""
    if opts.method != "ip":
        raise JaxwaiterError(f"SolverOptions.method = {opts.method!r} is invalid with dynamics = {type(dyn).__name__}: "
                             "nonlinear stage dynamics are solved by the interior point only (method = 'ip')")


def _start_program(scen: Scenario, dyn, s0, v0, lam0, rho0, opts: SolverOptions):
    s0, v0, c0 = interior_start_constraints(scen, s0, v0, dyn=dyn)
    return ip_start(scen, s0, v0, lam0, rho0, opts, c0, dyn)


def _zero_multipliers(scen: Scenario, dyn, s, v) -> Multipliers:
    """Zero multipliers of every row of the problem with the stage dynamics (a program, so that
    a warm solve does not trace the rows again for their shapes)."""
    shape = jax.eval_shape(lambda: stage_constraints(scen, s, v, dyn))
    return Multipliers(*(jnp.zeros(a.shape, a.dtype) for a in shape))


def _steps_program(scen: Scenario, dyn, carry, stop_at, opts: SolverOptions):
    return ip_iterations(scen, carry, stop_at, opts, dyn)


def _rollout_program(scen: Scenario, dyn, te, v):
    x0 = jnp.concatenate([start_state(scen), jnp.reshape(te, (1,)), stage_dynamics.start_extra(dyn, v.dtype)])
    return stage_dynamics.rollout(dyn, x0, v)


def postprocess_staged(scen: Scenario, dyn, st: SolverState, fine_factor: int) -> dict:
    """``postprocess.postprocess`` of the joint part of ``st`` (trajectory, torques, wrenches, rigid
    margins), with the extra states' rows appended to the node margins and terminal residual,
    the violation of every row (and of the dynamics' defects), and the stationarity and
    complementarity of the problem with the stage dynamics (pure JAX)."""
    n = n_dof(scen)
    ns0 = 3 * n + 1
    m0 = jax.eval_shape(lambda: postprocess_rows(scen, st)).shape[1]
    lam = st.lam
    head = st._replace(s=st.s[:, :ns0], lam=Multipliers(lam.node[:, :m0], lam.interval, lam.terminal[: 3 * n]))
    post = postprocess(scen, head, fine_factor)
    s, v = st.s, st.v
    c = stage_constraints(scen, s, v, dyn)
    a_k, b_k, dfc = stage_dynamics.jacobians(dyn, s, v)
    viol = jnp.maximum(violation(c), jnp.max(jnp.abs(dfc)))
    d = _derivatives(scen, s, v, lam.node, lam.interval, False, 1.0, dyn)
    stat, _ = stage_costates(scen, s, d, lam.node, lam.interval, lam.terminal, a_k, b_k, dyn)
    comp = jnp.maximum(jnp.max(jnp.abs(lam.node * c.node)), jnp.max(jnp.abs(lam.interval * c.interval)))
    post.update(node_margins=c.node, terminal_residual=c.terminal, max_violation=viol,
                max_violation_fine=jnp.maximum(post["max_violation_fine"], viol), stationarity=stat, complementarity=comp)
    return post


def postprocess_rows(scen: Scenario, st: SolverState):
    """The rigid node rows' shape of ``scen`` (for splitting the multipliers)."""
    n = n_dof(scen)
    return constraints(scen, st.s[:, : 3 * n + 1], st.v).node


def solve_staged(scen: Scenario, opts: SolverOptions, init: Solution | None, dyn) -> Solution:
    """``jaxwaiter.solve`` with the stage dynamics ``dyn`` (a ``dynamics.Nonlinear``)."""
    check_supported(opts, dyn)
    n, N = n_dof(scen), scen.N
    compile_time, reason = 0.0, ""
    if init is not None and np.shape(init.v) != (N, n):
        raise ValueError(f"init has controls of shape {np.shape(init.v)}; this scenario (N = {N}) needs {(N, n)}")
    popts = program_options(opts)
    show = opts.verbose >= 1

    def start_from(te0, v0, held):
        """The loop state from the controls v0 and final time te0, rolled out through f."""
        nonlocal compile_time
        roll, ct = cached("rollout-staged", _rollout_program, (), scen, dyn, te0, v0, cacheable=False)
        s0 = roll(scen, dyn, te0, v0)
        zero_exe, ct_z = cached("zeros-staged", _zero_multipliers, (), scen, dyn, s0, v0, cacheable=False)
        zeros = zero_exe(scen, dyn, s0, v0)
        same = held is not None and all(np.shape(a) == np.shape(b) for a, b in zip(held, zeros))
        lam0 = jax.tree_util.tree_map(jnp.asarray, held) if same else zeros
        rho0 = jnp.asarray(opts.al.rho_init)
        exe, ct2 = cached("start-staged", _start_program, (popts,), scen, dyn, s0, v0, lam0, rho0, show=show, cacheable=False)
        compile_time += ct + ct_z + ct2
        return exe(scen, dyn, s0, v0, lam0, rho0)

    def no_start(c) -> bool:
        return bool(stopped_at_start(c.st.status, c.st.outer))

    t0, ct0 = time.perf_counter(), compile_time
    carry = None
    if init is not None:
        carry = start_from(jnp.asarray(init.s[0, 3 * n]), jnp.asarray(init.v), init.multipliers)
        if no_start(carry):
            # a rigid optimum sits on its active rows; slowed down it may still violate the
            # extra rows (or, on a tilted tray, slip more): start from the default guess
            reason = "the warm start is not strictly feasible with the stage dynamics (not even slowed down): solved from the default initial guess"
            carry = None
    if carry is None:
        guess, why, ct = compiled_default_start(scen, opts)
        compile_time += ct
        if not bool(guess.check.feasible):
            raise JaxwaiterError(f"no start for {scen.name}: {why}")
        carry = start_from(guess.warm.s[0, 3 * n], guess.warm.v, None)
    solve_time = time.perf_counter() - t0 - (compile_time - ct0)
    stop = np.asarray(opts.ip.max_iterations, np.int32)
    steps_exe, ct = cached("steps-staged", _steps_program, (popts,), scen, dyn, carry, stop, show=show, cacheable=False)
    compile_time += ct
    t0 = time.perf_counter()
    carry = host_loop(lambda c, k: steps_exe(scen, dyn, c, k), carry, opts, show and progress.enabled())
    solve_time += time.perf_counter() - t0
    st = jax.tree_util.tree_map(jnp.asarray, ip_result(jax.tree_util.tree_map(np.asarray, carry), np))
    started = not bool(stopped_at_start(st.status, st.outer))
    if not started:
        reason = "no strictly feasible start: the initial guess (slowed down up to 2x) violates a row of the stage dynamics"
    post_exe, ct = cached("post-staged", postprocess_staged, (opts.fine_factor,), scen, dyn, st, show=show, cacheable=False)
    compile_time += ct
    post = post_exe(scen, dyn, st)
    rigid = tuple(constraint_names(scen))
    names = rigid + stage_dynamics.extra_row_names(dyn, st.s, st.lam.node.shape[1] - len(rigid))
    kkt = jnp.maximum(post["stationarity"], post["complementarity"])
    status, reason = report(int(st.status), post, names, scen.robot.joint_names, opts, reason, started=started,
                            iterations=int(st.outer))
    if status == int(Status.CONVERGED) and float(kkt) > opts.tol_kkt:
        status, reason = int(Status.MAX_ITERATIONS), f"converged flag overridden: KKT residual {float(kkt):.1e} above tol_kkt"
    ns0 = 3 * n + 1
    return Solution(
        status=jnp.asarray(status), multipliers=st.lam, kkt=kkt, outer_iterations=st.outer, inner_iterations=st.inner_total,
        rho=st.rho, s=st.s[:, :ns0], v=st.v, extra_states=st.s[:, ns0:], compile_time=compile_time, solve_time=solve_time,
        constraint_names=names, joint_names=scen.robot.joint_names, cup_names=scen.cup_names, reason=reason, **post,
    )


def refuse_traced(dyn) -> None:
    """The error for nonlinear stage dynamics on the differentiable path (``functional.solve_jax``)."""
    raise JaxwaiterError(f"dynamics = {type(dyn).__name__} is not supported with traced scenario numbers (jit / vmap / grad): "
                         "the differentiable solve, its polish and sensitivities take the problem's own triple integrator only")


__all__ = ["check_supported", "postprocess_staged", "refuse_traced", "solve_staged"]
