"""Sensitivities of the optimum: d t_e* / d (every number of the scenario) in one call.

``optimal_time_gradient(scenario)`` returns the solution and a ``Scenario``-shaped pytree of
derivatives of the optimal time: ``g.cups.mu0`` [k] (s per unit friction), ``g.cups.position``
[k, 2] (s/m), ``g.cups.mass`` [k] (s/kg; at fixed inertia), ``g.robot.qd_max`` [n]
(s per rad/s), ``g.q0``, ... They come from reverse mode through the optimality conditions of
the solution (``solver.sensitivity``), one solve plus one KKT solve, not by differentiating
the iterations. For derivatives of the whole trajectory use ``jax.jvp`` / ``jax.jacrev`` of
``jaxwaiter.solve_jax`` (see tests/test_studies.py).

The start is that of ``jaxwaiter.solve``: the default start (``solver.start.solve_start``) or
the warm start from ``init``, with the one fallback rule (``solver.start.fallback``) read, as
``solve`` reads it, from a solve that stopped before its first iteration. The gradient program
takes the start as an input (``solver.functional.solve_from``), so a cold and a warm-started
call, the design loop (``design.py``), the notebooks and the tests share one program per
problem structure and options.
"""

from __future__ import annotations

from types import SimpleNamespace

import jax

from .. import _cache
from ..scenario.scenario import Scenario
from ..solver.functional import solve_from
from ..solver.options import SolverOptions
from ..solver.programs import enable_persistent_cache
from ..solver.solution import Solution
from ..solver.start import Start, fallback, solve_start, warm_start
from ..solver.status import stopped_at_start


def _te_and_solution(sc: Scenario, start: Start, opts: SolverOptions):
    sol = solve_from(sc, start, opts)
    return sol.t_e, sol


def _value_and_grad(sc: Scenario, start: Start, opts: SolverOptions):
    return jax.value_and_grad(_te_and_solution, has_aux=True)(sc, start, opts)


def _warm(sc: Scenario, s, v, lam, rho) -> Start:
    # the fields of a Solution that a warm start reads (not the Solution: its reason is static)
    return warm_start(sc, SimpleNamespace(s=s, v=v, multipliers=lam, rho=rho))


def _functions(scen: Scenario, opts: SolverOptions):
    """The three compiled programs (default start, warm start, value and gradient), held in the bounded program cache (``jaxwaiter._cache``) by problem structure and
    options."""
    return (
        lambda sc: _cache.call("sens_start", solve_start, (opts,), sc),
        lambda sc, init: _cache.call("sens_warm", _warm, (), sc, init.s, init.v, init.multipliers, init.rho),
        lambda sc, start: _cache.call("sens_grad", _value_and_grad, (opts,), sc, start),
    )


def optimal_time_gradient(scen: Scenario, options: SolverOptions | None = None, init: Solution | None = None):
    """(solution, d t_e*/d scenario) of one scenario; ``init`` warm-starts from a solution of the
    same structure (the default guess where the interior point cannot start from it). The
    gradient is meaningful where the solution's status is converged or acceptable (check
    ``solution.status``); where no default start was found the status says so (INFEASIBLE only
    with a certificate, ``solver.feasibility``)."""
    enable_persistent_cache()
    opts = options or SolverOptions()
    default, warm, vg = _functions(scen, opts)
    start = default(scen) if init is None else warm(scen, init)
    (_, sol), grad = vg(scen, start)
    if init is not None:
        # as in ``jaxwaiter.solve``: a warm start the method cannot start from stops before its
        # first iteration, and the solve falls back to the default start
        start = fallback(not bool(stopped_at_start(sol.status, sol.outer_iterations)), start, lambda: default(scen))
        if bool(start.fell_back):
            (_, sol), grad = vg(scen, start)
    return sol, grad


__all__ = ["optimal_time_gradient"]
