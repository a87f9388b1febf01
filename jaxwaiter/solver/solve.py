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

import time
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from .. import progress
from ..problem import constraint_names, n_dof
from ..scenario.scenario import Scenario, load_scenario
from . import driver
from .dynamics import Linear
from .functional import solve_jax, warm_start_from
from .options import SolverOptions
from .postprocess import postprocess
from .programs import cached, enable_persistent_cache, program_options
from .reason import final_status
from .solution import Solution
from .staged import refuse_traced, solve_staged
from .start import default_start
from .status import Status, stopped_at_start
from .types import SolverState


def _is_traced(tree) -> bool:
    return any(isinstance(x, jax.core.Tracer) for x in jax.tree_util.tree_leaves(tree))


def _iterate(scen: Scenario, s0, v0, lam0, rho0, opts: SolverOptions):
    """The solver loop from (s0, v0, lam0, rho0) as compiled pieces: (state, compile seconds,
    solve seconds). With ``opts.verbose`` >= 1 one iteration per call and a progress line after
    each (shown where ``progress.enabled()``); otherwise one call up to the iteration cap."""
    popts = program_options(opts)
    show = opts.verbose >= 1
    cacheable = opts.verbose < 2  # verbose 2: host callbacks inside the iterations
    start_exe, ct = cached("start", driver.start, (popts,), scen, s0, v0, lam0, rho0, show=show, cacheable=cacheable)
    t0 = time.perf_counter()
    carry = start_exe(scen, s0, v0, lam0, rho0)
    solve_time = time.perf_counter() - t0
    stop = np.asarray(driver.max_iterations(opts), np.int32)
    steps_exe, ct2 = cached("steps", driver.iterations, (popts,), scen, carry, stop, show=show, cacheable=cacheable)
    ct += ct2
    t0 = time.perf_counter()
    carry = driver.host_loop(lambda c, k: steps_exe(scen, c, k), carry, opts, show and progress.enabled())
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
        if nonlinear:
            refuse_traced(dynamics)

        return solve_jax(scen, options, init)
    if isinstance(scen, str):
        scen = load_scenario(scen)
    if not isinstance(scen, Scenario):
        raise TypeError(f"scenario_or_problem = {type(scen).__name__} is invalid: a Scenario, a built-in name or a TOML path")
    opts = options or SolverOptions()
    if nonlinear:
        return solve_staged(scen, opts, init, dynamics)
    compile_time = 0.0
    reason = ""
    warm_fallback = False  # init given, but the interior point could not start from it
    if init is not None:
        n = n_dof(scen)
        if np.shape(init.s) != (scen.N + 1, 3 * n + 1):
            raise ValueError(f"init has state shape {np.shape(init.s)}; this scenario needs {(scen.N + 1, 3 * n + 1)}")
        # re-impose the start state and roll out: a consistent warm start
        s0, v0, lam0, rho0 = warm_start_from(scen, init)
        feasible, start_status = True, int(Status.INFEASIBLE)
    else:
        s0, v0, lam0, rho0, feasible, start_status, reason, ct = default_start(scen, opts)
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
            s0, v0, lam0, rho0, feasible, start_status, reason, ct = default_start(scen, opts)
            compile_time += ct
            st = st._replace(status=jnp.asarray(start_status))
            if feasible:
                st, ct, more = _iterate(scen, s0, v0, lam0, rho0, opts)
                compile_time += ct
                solve_time += more

    exe, ct = cached("post", postprocess, (opts.fine_factor,), scen, st, show=opts.verbose >= 1)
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
