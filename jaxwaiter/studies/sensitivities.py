"""Sensitivities of the optimum: d t_e* / d (every number of the scenario) in one call.

``optimal_time_gradient(scenario)`` returns the solution and a ``Scenario``-shaped pytree of
derivatives of the optimal time: ``g.cups.mu0`` [k] (s per unit friction), ``g.cups.position``
[k, 2] (s/m), ``g.cups.mass`` [k] (s/kg; at fixed inertia), ``g.robot.qd_max`` [n]
(s per rad/s), ``g.q0``, ... They come from reverse mode through the optimality conditions of
the solution (``solver.sensitivity``), one solve plus one KKT solve, not by differentiating
the iterations. For derivatives of the whole trajectory use ``jax.jvp`` / ``jax.jacrev`` of
``jaxwaiter.solve_jax`` (see tests/test_studies.py).

The compiled function is cached by problem structure and options and always takes a warm
start, so the design loop (``design.py``), the notebooks and the tests share one program.
"""

from __future__ import annotations

from types import SimpleNamespace

import jax

from .. import _cache
from ..scenario.scenario import Scenario
from ..solver.functional import WarmStart, default_start, solve_jax, warm_start_from
from ..solver.options import SolverOptions
from ..solver.solution import Solution
from ..solver.programs import enable_persistent_cache
from ..solver.status import stopped_at_start


def _te_and_solution(sc: Scenario, warm: WarmStart, opts: SolverOptions):
    sol = solve_jax(sc, opts, warm)
    return sol.t_e, sol


def _value_and_grad(sc: Scenario, warm: WarmStart, opts: SolverOptions):
    return jax.value_and_grad(_te_and_solution, has_aux=True)(sc, warm, opts)


def _warm_from(sc: Scenario, s, v, lam, rho) -> WarmStart:
    # the fields of a Solution that a warm start reads (not the Solution: its reason is static)
    return warm_start_from(sc, SimpleNamespace(s=s, v=v, multipliers=lam, rho=rho))


def _functions(scen: Scenario, opts: SolverOptions):
    """The three compiled programs (default start, warm start, value and gradient), held in the
    bounded program cache (``jaxwaiter._cache``) by problem structure and options."""
    return (
        lambda sc: _cache.call("sens_start", default_start, (opts,), sc),
        lambda sc, init: _cache.call("sens_warm", _warm_from, (), sc, init.s, init.v, init.multipliers, init.rho),
        lambda sc, warm: _cache.call("sens_grad", _value_and_grad, (opts,), sc, warm),
    )


def optimal_time_gradient(scen: Scenario, options: SolverOptions | None = None, init: Solution | None = None):
    """(solution, d t_e*/d scenario) of one scenario; ``init`` warm-starts from a solution of the
    same structure (the default guess where the interior point cannot start from it). The gradient is meaningful where the solution's status is converged or
    acceptable (check ``solution.status``); where no default start was found the status
    says so (INFEASIBLE only with a certificate, ``solver.feasibility``)."""
    import jax.numpy as jnp

    enable_persistent_cache()
    opts = options or SolverOptions()
    start, warm_from, vg = _functions(scen, opts)
    warm, feasible, no_start = (warm_from(scen, init), True, None) if init is not None else start(scen)
    (_, sol), grad = vg(scen, warm)
    if init is not None and stopped_at_start(sol.status, sol.outer_iterations):
        # the interior point found no strictly feasible start near the warm start: the default guess
        warm, feasible, no_start = start(scen)
        (_, sol), grad = vg(scen, warm)
    if not bool(feasible):  # INFEASIBLE only with a certificate (``solver.feasibility``)
        sol = type(sol)(**{**sol.__dict__, "status": jnp.asarray(no_start)})
    return sol, grad


__all__ = ["optimal_time_gradient"]
