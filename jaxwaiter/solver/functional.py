"""The solver as one pure JAX function: ``solve_jax(scenario, options) -> Solution``.

``jaxwaiter.solve`` is a host wrapper (ahead-of-time compile cache, timings, readable
reasons). This module is the same computation without any host step, so it composes with
``jax.jit``, ``jax.vmap`` (sweeps), sharding, ``jax.grad`` / ``jax.jacrev`` / ``jax.jvp``
(sensitivities of the optimum, see ``sensitivity.py``). ``solve`` calls it when it is given
traced numbers.

Compile it with ``jaxwaiter.jit`` (``jax.jit`` plus ``jaxwaiter.compiler_options()``), not
plain ``jax.jit``: on the CPU the default XLA fusion emitters make the Hessian program of the
component-form Newton-Euler some 1000 times slower (``jaxwaiter/_xla.py``).

Statuses are decided inside the function: INFEASIBLE where a constraint is violated at the
start or goal, held at rest (a cup that slips at rest, say: ``feasibility.py``), MAX_ITERATIONS
where no start was found otherwise, NAN where the
iterate stopped being finite (the last finite iterate is kept), and CONVERGED is downgraded to
MAX_ITERATIONS whenever the violation at the nodes exceeds ``tol_feas``. ``Solution.reason``
is empty here (it is a static string); ``solve`` fills it in.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from ..problem import constraint_names, n_dof, start_state
from ..scenario.scenario import Scenario
from .init import initial_guess
from .integrator import rollout
from .ip import interior_start_constraints, strictly_inside
from .kkt import zero_multipliers
from .options import SolverOptions
from .postprocess import postprocess
from .sensitivity import optimum
from .solution import Solution
from .status import Status
from .types import Multipliers, SolverState


class WarmStart(NamedTuple):
    """A starting point of the outer loop: node states ``s`` [N+1, 3m+1], controls ``v`` [N, m],
    multipliers and penalty ``rho`` []."""

    s: Any
    v: Any
    lam: Multipliers
    rho: Any


def default_start(scen: Scenario, opts: SolverOptions) -> tuple[WarmStart, Any, Any]:
    """The quintic initial guess (``init.initial_guess``) with zero multipliers; also returns
    ``feasible`` [] bool (False: no slow motion meets the constraints) and the status [] int32
    of a solve without a start (INFEASIBLE only with the certificate of ``feasibility.py``, a
    row > 0 at the start or goal; else MAX_ITERATIONS)."""
    g = initial_guess(scen, margin=opts.init_margin, margin_fraction=opts.init_margin_fraction)
    lam = zero_multipliers(scen, g.s, g.v)
    return WarmStart(g.s, g.v, lam, jnp.asarray(opts.al.rho_init, g.s.dtype)), g.feasible, g.check.no_start_status()


def warm_start_usable(scen: Scenario, warm: WarmStart, opts: SolverOptions):
    """[] bool: whether the chosen method can start from ``warm``. Always for 'al'; the interior
    point needs the start, or the same path slowed down (``ip.interior_start``), strictly inside
    every constraint. A previous optimum of a *different* scenario often is not (tighter
    friction, a cup moved outward: slowing a tilted-tray optimum down makes slip worse); the
    solvers then start from the default guess instead of reporting INFEASIBLE."""
    if opts.method != "ip":
        return jnp.asarray(True)
    return strictly_inside(interior_start_constraints(scen, warm.s, warm.v)[2])


def warm_start_from(scen: Scenario, sol: Solution) -> WarmStart:
    """Warm start from a previous solution of a problem with the same structure: its controls,
    final time, multipliers and penalty, rolled out from this scenario's start."""
    n = n_dof(scen)
    s = rollout(start_state(scen), sol.s[0, 3 * n], sol.v, scen.N)
    return WarmStart(s, sol.v, sol.multipliers, jnp.asarray(sol.rho, s.dtype))


def solve_jax(scen: Scenario, options: SolverOptions | None = None, init: Solution | WarmStart | None = None) -> Solution:
    """Solve one scenario, entirely in JAX (jit / vmap / grad compatible).

    Args:
      scen: the scenario; its numbers may be traced (vmap over a batch of scenarios, grad
        with respect to masses, positions, friction, limits).
      options: ``SolverOptions`` (static).
      init: None (default quintic start), a previous ``Solution`` (the default start where
        the method cannot start from it, ``warm_start_usable``) or a ``WarmStart`` of the same
        structure (used as given).
    Returns a ``Solution`` whose ``t_e``, ``q``, ``qd``, ... are differentiable with respect to
    the scenario's numbers through the optimality conditions (``sensitivity.optimum``).
    """
    opts = options or SolverOptions()
    if init is None:
        warm, feasible, no_start = default_start(scen, opts)
    else:
        feasible, no_start = jnp.asarray(True), jnp.asarray(int(Status.MAX_ITERATIONS))
        if isinstance(init, Solution):
            # an unusable previous solution (``warm_start_usable``) falls back to the default guess
            warm = warm_start_from(scen, init)
            cold, cold_feasible, no_start = default_start(scen, opts)
            usable = warm_start_usable(scen, warm, opts)
            warm = jax.tree_util.tree_map(lambda w, c: jnp.where(usable, w, c), warm, cold)
            feasible = usable | cold_feasible
        else:
            warm = init  # a WarmStart is used as given (check it with ``warm_start_usable``)
    warm = jax.lax.stop_gradient(warm)  # the optimum does not depend on where the search began
    st: SolverState = optimum(scen, warm.s, warm.v, warm.lam, warm.rho, opts)
    post = postprocess(scen, st, opts.fine_factor)
    status = st.status
    # no start: INFEASIBLE only with the certificate, else not converged
    status = jnp.where(feasible, status, no_start)
    status = jnp.where((status == int(Status.CONVERGED)) & (post["max_violation"] > opts.tol_feas), int(Status.MAX_ITERATIONS), status)
    return Solution(
        status=status.astype(jnp.int32),
        multipliers=st.lam,
        kkt=jnp.maximum(post["stationarity"], post["complementarity"]),
        outer_iterations=st.outer,
        inner_iterations=st.inner_total,
        rho=st.rho,
        s=st.s,
        v=st.v,
        compile_time=jnp.zeros(()),
        solve_time=jnp.zeros(()),
        constraint_names=tuple(constraint_names(scen)),
        joint_names=scen.robot.joint_names,
        cup_names=scen.cup_names,
        reason="",
        **post,
    )


__all__ = ["WarmStart", "default_start", "solve_jax", "warm_start_from", "warm_start_usable"]
