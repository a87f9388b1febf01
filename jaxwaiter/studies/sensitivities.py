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

from typing import Any

import jax

from .._xla import jit as xla_jit
from ..scenario.scenario import Scenario
from ..solver.functional import WarmStart, default_start, solve_jax, warm_start_from
from ..solver.options import SolverOptions
from ..solver.solution import Solution
from ..solver.solve import enable_persistent_cache

_FNS: dict[Any, Any] = {}


def _functions(scen: Scenario, opts: SolverOptions):
    key = (jax.tree_util.tree_structure(scen), opts)
    if key not in _FNS:

        def te(sc, warm: WarmStart):
            sol = solve_jax(sc, opts, warm)
            return sol.t_e, sol

        _FNS[key] = (
            xla_jit(lambda sc: default_start(sc, opts)),
            xla_jit(warm_start_from),
            xla_jit(jax.value_and_grad(te, has_aux=True)),
        )
    return _FNS[key]


def optimal_time_gradient(scen: Scenario, options: SolverOptions | None = None, init: Solution | None = None):
    """(solution, d t_e*/d scenario) of one scenario; ``init`` warm-starts from a solution of the
    same structure (the default guess where the interior point cannot start from it). The gradient is meaningful where the solution's status is converged or
    acceptable (check ``solution.status``); where the default start is infeasible the status
    says so."""
    from ..solver.status import Status, stopped_at_start
    import jax.numpy as jnp

    enable_persistent_cache()
    opts = options or SolverOptions()
    start, warm_from, vg = _functions(scen, opts)
    warm, feasible = (warm_from(scen, init), True) if init is not None else start(scen)
    (_, sol), grad = vg(scen, warm)
    if init is not None and stopped_at_start(sol.status, sol.outer_iterations):
        # the interior point found no strictly feasible start near the warm start: the default guess
        warm, feasible = start(scen)
        (_, sol), grad = vg(scen, warm)
    if not bool(feasible):
        sol = type(sol)(**{**sol.__dict__, "status": jnp.asarray(int(Status.INFEASIBLE))})
    return sol, grad


__all__ = ["optimal_time_gradient"]
