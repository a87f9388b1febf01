"""``jaxwaiter.solve``: scenario -> time-optimal ``Solution``.

Compiled solvers are cached by problem structure (the pytree structure of the scenario, the
shapes, and the options); every number is a traced input, so a second scenario with the same
structure reuses the compiled code. The programs are also stored as serialized StableHLO next
to JAX's persistent compilation cache (directory ``$JAXWAITER_CACHE_DIR``, default
``~/.cache/jaxwaiter/jax``), so a second process neither traces nor compiles them again
(``programs.py``).

The solver runs as a host loop over one compiled program of iterations, called with the
iteration count at which to stop (a traced number): one call up to the cap, or, with
``SolverOptions.verbose = 1``, one call per iteration and a progress line after each
(``jaxwaiter.progress``). Both run the same program, so they give the same iterates.
"""

from __future__ import annotations

import dataclasses
import os
import time
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from .. import progress
from ..dynamics.contact import required_friction
from ..problem import (
    constraint_names, interpolate, interval_constraints, joint_physical, n_dof, node_constraints_from, objective, start_state,
    terminal_residual, torques_and_wrenches,
)
from ..scenario.scenario import Scenario, load_scenario
from .al import Constraints, SolverState, violation, zero_multipliers
from . import driver
from .dynamics import Linear
from .init import initial_guess, rollout
from .options import SolverOptions
from .reason import final_status, start_failure
from .solution import Solution
from .programs import compiled
from .status import Status, stopped_at_start

_CACHE_SET = False

def enable_persistent_cache(path: str | None = None) -> str:
    """Point JAX's persistent compilation cache at ``path`` (default: $JAXWAITER_CACHE_DIR or
    ~/.cache/jaxwaiter/jax). Returns the directory."""
    global _CACHE_SET
    path = path or os.environ.get("JAXWAITER_CACHE_DIR") or os.path.join(os.path.expanduser("~"), ".cache", "jaxwaiter", "jax")
    if path == "off":  # JAXWAITER_CACHE_DIR=off: no persistent cache
        return path
    if not _CACHE_SET:
        os.makedirs(path, exist_ok=True)
        jax.config.update("jax_compilation_cache_dir", path)
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)
        _CACHE_SET = True
    return path


def _initial(scen: Scenario, margin, fraction):
    g = initial_guess(scen, margin=margin, margin_fraction=fraction)
    return g, zero_multipliers(scen, g.s, g.v)


_LABELS = {"init": "initial guess", "start": "solver start", "steps": "solver", "post": "post-processing"}


def _program_options(opts: SolverOptions) -> SolverOptions:
    """The options the programs are compiled with: progress (verbose 1) is printed by the host
    loop, so it shares the programs of a quiet solve; verbose 2 puts host callbacks inside."""
    return dataclasses.replace(opts, verbose=0) if opts.verbose < 2 else opts


def _default_start(scen: Scenario, opts: SolverOptions):
    """(s0, v0, lam0, rho0, feasible, status, reason, compile seconds) of the default initial guess;
    ``status``: where no start was found, INFEASIBLE with a certificate (a row violated at the
    start or goal, fixed at rest), else MAX_ITERATIONS (no start along the default path: not a
    proof that none exists)."""
    exe, ct = _compiled("init", _initial, (opts.init_margin, opts.init_margin_fraction), scen, show=opts.verbose >= 1)
    guess, lam0 = exe(scen)
    feasible, reason = bool(guess.feasible), ""
    status = int(Status.MAX_ITERATIONS)
    if not feasible:
        status, reason = start_failure(constraint_names(scen), guess.check, opts)
    return guess.s, guess.v, lam0, jnp.asarray(opts.rho_init), feasible, status, reason, ct


def postprocess(scen: Scenario, st: SolverState, fine_factor: int) -> dict:
    """Physical trajectory, torques, wrenches, margins, fine-grid violation and KKT residual of a
    solver state (pure JAX; shared by ``solve`` and ``functional.solve_jax``)."""
    n, N = n_dof(scen), scen.N
    s, v = st.s, st.v
    te = s[0, 3 * n]
    thetas = (jnp.arange(1, fine_factor) / fine_factor).astype(s.dtype)
    fine_s = jax.vmap(lambda x, u: jax.vmap(lambda th: interpolate(x, u, th, N))(thetas))(s[:-1], v)

    def at_state(x):
        # one Newton-Euler pass per state gives the torques, wrenches and node constraints
        ph_x = joint_physical(scen, x)
        tau_x, wrench_x = torques_and_wrenches(scen, ph_x.q, ph_x.qd, ph_x.qdd)
        return ph_x, tau_x, wrench_x, node_constraints_from(scen, ph_x, tau_x, wrench_x)

    # the nodes and the fine grid between them in one batch
    ph_all, tau_all, wrench_all, c_all = jax.vmap(at_state)(jnp.concatenate([s, fine_s.reshape(-1, s.shape[1])]))
    ph = jax.tree_util.tree_map(lambda a: a[: N + 1], ph_all)
    tau, wrench = tau_all[: N + 1], wrench_all[: N + 1]
    ci = jax.vmap(lambda x, u: interval_constraints(scen, x, u))(s[:-1], v)
    c = Constraints(c_all[: N + 1], ci, terminal_residual(scen, s[-1]))
    fine_c = c_all[N + 1 :]
    viol = violation(c)
    fine_viol = jnp.maximum(viol, jnp.max(jnp.maximum(fine_c, 0.0)))
    # smallest mu at which each cup's slip and twist conditions hold at every node and fine-grid state
    min_friction = jnp.max(required_friction(wrench_all, scen.cups, scen.slip_twist_coupling), axis=0)
    from .al import kkt_residual

    stat, comp = kkt_residual(scen, s, v, st.lam, c)
    return dict(
        t_e=te,
        time=jnp.linspace(0.0, 1.0, N + 1) * te,
        q=ph.q,
        qd=ph.qd,
        qdd=ph.qdd,
        u=(v if not scen.path_following else v[:, :1] * (scen.qe - scen.q0)[None, :]) / te**3,
        tau=tau,
        wrench=wrench,
        node_margins=c.node,
        jerk_margins=c.interval,
        terminal_residual=c.terminal,
        objective=objective(scen, s, v),
        max_violation=viol,
        max_violation_fine=fine_viol,
        min_friction=min_friction,
        stationarity=stat,
        complementarity=comp,
    )


def _is_traced(tree) -> bool:
    return any(isinstance(x, jax.core.Tracer) for x in jax.tree_util.tree_leaves(tree))


def _compiled(name: str, fn, static: tuple, *args, show: bool = False, cacheable: bool = True):
    """``programs.compiled`` with the persistent cache's directory; returns (program, seconds)."""
    return compiled(name, fn, static, *args, cache_dir=enable_persistent_cache(), label=_LABELS.get(name, name),
                    show=show, cacheable=cacheable)


def _iterate(scen: Scenario, s0, v0, lam0, rho0, opts: SolverOptions):
    """The solver loop from (s0, v0, lam0, rho0) as compiled pieces: (state, compile seconds,
    solve seconds). With ``opts.verbose`` >= 1 one iteration per call and a progress line after
    each (shown where ``progress.enabled()``); otherwise one call up to the iteration cap."""
    popts = _program_options(opts)
    show = opts.verbose >= 1
    cacheable = opts.verbose < 2  # verbose 2: host callbacks inside the iterations
    start_exe, ct = _compiled("start", driver.start, (popts,), scen, s0, v0, lam0, rho0, show=show, cacheable=cacheable)
    t0 = time.perf_counter()
    carry = start_exe(scen, s0, v0, lam0, rho0)
    solve_time = time.perf_counter() - t0
    cap = driver.max_iterations(opts)
    stop = np.asarray(cap, np.int32)
    steps_exe, ct2 = _compiled("steps", driver.iterations, (popts,), scen, carry, stop, show=show, cacheable=cacheable)
    ct += ct2
    chunked = show and progress.enabled()
    t0 = time.perf_counter()
    while True:
        st = driver.state(carry, opts)
        outer = int(st.outer)
        if bool(st.done) or outer >= cap:
            break
        if chunked:
            before = carry
            carry = steps_exe(scen, carry, np.asarray(outer + 1, np.int32))
            progress.update(driver.progress_line(before, carry, opts))
        else:
            carry = steps_exe(scen, carry, stop)
    carry = jax.block_until_ready(carry)
    solve_time += time.perf_counter() - t0
    st = driver.result(jax.tree_util.tree_map(np.asarray, carry), opts, np)
    return jax.tree_util.tree_map(jnp.asarray, st), ct, solve_time


def solve(scenario_or_problem: Any, *, options: SolverOptions | None = None, init: Solution | None = None,
          dynamics: Any = None) -> Solution:
    """Solve the time-optimal waiter-motion problem of a scenario.

    Args:
      scenario_or_problem: a ``Scenario`` (or a built-in name / TOML path).
      options: ``SolverOptions`` (defaults if None).
      init: a previous ``Solution`` of a problem with the same structure: warm start from its
        iterate, multipliers and penalty. Where the interior-point method cannot start from it
        (not strictly feasible for this scenario even slowed down), the default initial guess
        is used and ``solution.reason`` says so.
      dynamics: the stage dynamics: None (the problem's own triple integrator) or a
        ``solver.dynamics.Nonlinear`` step with extra states after t_e (interior point only,
        ``staged.py``): the start's extra states are its controls and final time rolled out
        through f, and ``solution.extra_states`` holds their trajectory.
    Returns a ``Solution``; check ``solution.status`` / ``solution.message``.

    Called with traced numbers (inside ``jax.jit``, ``jax.vmap``, ``jax.grad``), it runs the
    pure path ``functional.solve_jax``, so ``jax.grad(lambda mu: solve(with_params(scen,
    mu0=mu)).t_e)(0.5)`` differentiates the optimal time through the optimality conditions
    (``sensitivity.py``).
    """
    enable_persistent_cache()
    scen = scenario_or_problem
    nonlinear = dynamics is not None and not isinstance(dynamics, Linear)
    if isinstance(scen, Scenario) and _is_traced(scen):
        # inside jit / vmap / grad: the pure, differentiable path (no host steps)
        from .functional import solve_jax

        if nonlinear:
            from .staged import refuse_traced

            refuse_traced(dynamics)

        return solve_jax(scen, options, init)
    if isinstance(scen, str):
        scen = load_scenario(scen)
    if not isinstance(scen, Scenario):
        raise TypeError(f"scenario_or_problem = {type(scen).__name__} is invalid: a Scenario, a built-in name or a TOML path")
    opts = options or SolverOptions()
    if nonlinear:
        from .staged import solve_staged

        return solve_staged(scen, opts, init, dynamics)
    compile_time = 0.0
    reason = ""
    warm_fallback = False  # init given, but the interior point could not start from it
    if init is not None:
        n = n_dof(scen)
        if np.shape(init.s) != (scen.N + 1, 3 * n + 1):
            raise ValueError(f"init has state shape {np.shape(init.s)}; this scenario needs {(scen.N + 1, 3 * n + 1)}")
        # re-impose the start state and roll out: a consistent warm start
        y0 = start_state(scen)
        s0 = rollout(y0, init.s[0, 3 * n], init.v, scen.N)
        v0, lam0, rho0 = init.v, init.multipliers, jnp.asarray(init.rho)
        feasible, start_status = True, int(Status.INFEASIBLE)
    else:
        s0, v0, lam0, rho0, feasible, start_status, reason, ct = _default_start(scen, opts)
        compile_time += ct

    st, solve_time = SolverState(
        s=s0, v=v0, lam=lam0, rho=rho0, reg=jnp.asarray(0.0), outer=jnp.asarray(0), inner_total=jnp.asarray(0),
        violation=jnp.asarray(np.inf), kkt=jnp.asarray(np.inf), status=jnp.asarray(start_status),
        done=jnp.asarray(True), stall=jnp.asarray(0), still=jnp.asarray(0),
    ), 0.0
    if feasible:
        st, ct, solve_time = _iterate(scen, s0, v0, lam0, rho0, opts)
        compile_time += ct
        if init is not None and stopped_at_start(st.status, st.outer):
            # the interior point found no strictly feasible start near the warm start (not even
            # slowed down: tighter friction, say): solve from the default guess instead
            warm_fallback = True
            s0, v0, lam0, rho0, feasible, start_status, reason, ct = _default_start(scen, opts)
            compile_time += ct
            st = st._replace(status=jnp.asarray(start_status))
            if feasible:
                st, ct, more = _iterate(scen, s0, v0, lam0, rho0, opts)
                compile_time += ct
                solve_time += more

    exe, ct = _compiled("post", postprocess, (opts.fine_factor,), scen, st, show=opts.verbose >= 1)
    compile_time += ct
    post = exe(scen, st)
    # never report success with violated constraints; every stop at the cap says why
    status, reason = final_status(int(st.status), post, constraint_names(scen), scen.robot.joint_names, opts, reason,
                                  started=feasible)
    if warm_fallback:
        note = "the warm start is not strictly feasible here (not even slowed down): solved from the default initial guess"
        reason = f"{reason}; {note}" if reason else note
    kkt = jnp.maximum(post["stationarity"], post["complementarity"])
    return Solution(
        status=jnp.asarray(status),
        multipliers=st.lam,
        kkt=kkt,
        outer_iterations=st.outer,
        inner_iterations=st.inner_total,
        rho=st.rho,
        s=st.s,
        v=st.v,
        compile_time=compile_time,
        solve_time=solve_time,
        constraint_names=tuple(constraint_names(scen)),
        joint_names=scen.robot.joint_names,
        cup_names=scen.cup_names,
        reason=reason,
        **post,
    )
