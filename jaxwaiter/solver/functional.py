"""The solver as one pure JAX function: ``solve_jax(scenario, options) -> Solution``.

The pipeline is ``solve_start`` (the default start, or a warm start with its fallback:
``start.py``) -> the iterations (``sensitivity.optimum``, i.e. ``driver.run``) -> the result
(``start.no_start_state`` where no start was found) -> the post-processing
(``postprocess.postprocess``) and the final status (``status.final_status``) -> ``solution``.
``jaxwaiter.solve`` runs the same pieces as ahead-of-time compiled, cached programs, with
host-side timings, progress and reason texts (``solve.py``). This module runs them in one
traced computation without any host step, so it composes with
``jax.jit``, ``jax.vmap`` (sweeps), sharding, ``jax.grad`` / ``jax.jacrev`` / ``jax.jvp``
(sensitivities of the optimum, see ``sensitivity.py``). ``solve`` calls it when it is given
traced numbers.

Compile it with ``jaxwaiter.jit`` (``jax.jit`` plus ``jaxwaiter.compiler_options()``), not
plain ``jax.jit``: on the CPU the default XLA fusion emitters make the Hessian program of the
component-form Newton-Euler some 1000 times slower (``jaxwaiter/_xla.py``).

Statuses are decided inside the function: INFEASIBLE where a constraint is violated at the
start or goal, held at rest (a cup that slips at rest, say: ``feasibility.py``), MAX_ITERATIONS
where no start was found otherwise (the iterate is then the start, as ``solve`` returns it),
NAN where the iterate stopped being finite (the last finite iterate is kept), and CONVERGED is
downgraded to MAX_ITERATIONS whenever the violation at the nodes exceeds ``tol_feas``. ``Solution.reason``
is empty here (it is a static string); ``solve`` fills it in.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from ..problem import constraint_names
from ..scenario.scenario import Scenario
from .options import SolverOptions
from .postprocess import postprocess
from .sensitivity import optimum
from .solution import Solution
from .start import Start, WarmStart, or_no_start, solve_start
from .status import final_status
from .types import SolverState


def iterate(scen: Scenario, start: Start, opts: SolverOptions) -> SolverState:
    """The solver state from ``start``: the iterations of the chosen method (differentiable in
    ``scen`` through the optimality conditions, ``sensitivity.optimum``), or, where no start was
    found, ``start.no_start_state``."""
    warm = jax.lax.stop_gradient(start.warm)  # the optimum does not depend on where the search began
    return or_no_start(start, optimum(scen, warm.s, warm.v, warm.lam, warm.rho, opts))


def solution(scen: Scenario, st: SolverState, post: dict, status, reason: str = "", compile_time=None,
             solve_time=None) -> Solution:
    """The ``Solution`` of the solver state ``st``, its post-processing ``post`` and ``status``
    (``solve_jax``; ``solve`` adds the reason and its host timings)."""
    return Solution(
        status=jnp.asarray(status),
        multipliers=st.lam,
        kkt=jnp.maximum(post["stationarity"], post["complementarity"]),
        outer_iterations=st.outer,
        inner_iterations=st.inner_total,
        rho=st.rho,
        s=st.s,
        v=st.v,
        compile_time=jnp.zeros(()) if compile_time is None else compile_time,
        solve_time=jnp.zeros(()) if solve_time is None else solve_time,
        constraint_names=tuple(constraint_names(scen)),
        joint_names=scen.robot.joint_names,
        cup_names=scen.cup_names,
        reason=reason,
        **post,
    )


def solve_from(scen: Scenario, start: Start, opts: SolverOptions) -> Solution:
    """The pipeline after the start: iterations, result, post-processing, final status."""
    st = iterate(scen, start, opts)
    post = postprocess(scen, st, opts.fine_factor)
    return solution(scen, st, post, final_status(st.status, post["max_violation"], opts))


def solve_jax(scen: Scenario, options: SolverOptions | None = None, init: Solution | WarmStart | None = None) -> Solution:
    """Solve one scenario, entirely in JAX (jit / vmap / grad compatible).

    Args:
      scen: the scenario; its numbers may be traced (vmap over a batch of scenarios, grad
        with respect to masses, positions, friction, limits).
      options: ``SolverOptions`` (static).
      init: None (default quintic start), a previous ``Solution`` (the default start where
        the method cannot start from it, ``start.fallback``) or a ``start.WarmStart`` of the
        same structure (used as given).
    Returns a ``Solution`` whose ``t_e``, ``q``, ``qd``, ... are differentiable with respect to
    the scenario's numbers through the optimality conditions (``sensitivity.optimum``).
    """
    opts = options or SolverOptions()
    return solve_from(scen, solve_start(scen, opts, init), opts)


__all__ = ["iterate", "solution", "solve_from", "solve_jax"]
