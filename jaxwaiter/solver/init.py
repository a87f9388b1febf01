"""Default initial guess: a rest-to-rest quintic profile, projected onto the exact terminal
conditions of the discrete integrator, then slowed down until every constraint holds with a
margin (start from a feasible slow motion and let the solver shorten it). The margin of each
row is capped by a fraction of its slack at rest (``feasibility.py``), so that tight friction
or a torque limit just above the static load still leaves a strictly interior start."""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from ..problem import (
    POSITION_GROUPS,
    constraint_layout,
    interval_constraints,
    n_dof,
    node_constraints,
    start_state,
    time_scaled_node_constraints,
    time_scaling,
)
from ..scenario.scenario import Scenario
from .detour import detour_controls
from .feasibility import RestFeasibility, StartCheck, rest_feasibility
from .integrator import quintic_controls, rollout


class InitialGuess(NamedTuple):
    """Consistent node states ``s`` [N+1, 3n+1], controls ``v`` [N, n], and ``feasible``: a
    final time was found at which every constraint holds with the margin."""

    s: Any
    v: Any
    feasible: Any
    max_constraint: Any
    worst_row: Any
    """Index of the node-constraint row that is largest at the returned guess (-1: a jerk row)."""
    rest: RestFeasibility
    """The path's constraints at rest: the start margins and the certificate of infeasibility."""

    @property
    def check(self) -> StartCheck:
        """Whether a start was found, and why not (``feasibility.StartCheck``)."""
        return StartCheck(self.feasible, self.max_constraint, self.worst_row, self.rest.verdict)


def max_constraint(scenario: Scenario, s, v, margin=0.0):
    """Largest normalised constraint value over all nodes and intervals, plus ``margin`` for
    all but the joint-position rows (a start or goal may lie close to a joint limit; the
    quintic path stays between them). Returns (value, worst node row or -1 for jerk)."""
    cn = jax.vmap(lambda x: node_constraints(scenario, x))(s)
    return _worst(scenario, cn, s, v, margin)


def _worst(scenario: Scenario, cn, s, v, margin, node_margin=None):
    """``max_constraint`` from the node constraints ``cn`` [N+1, m] of (s, v); ``node_margin``
    [N+1, m]: the margin of every node row instead of ``margin`` (the jerk rows keep ``margin``)."""
    ci = jax.vmap(lambda x, u: interval_constraints(scenario, x, u))(s[:-1], v)
    if node_margin is None:
        node_margin = jnp.where(constraint_layout(scenario).mask(*POSITION_GROUPS), 0.0, margin)[None, :]
    rows = jnp.max(cn + node_margin, axis=0)
    worst_node, worst_int = jnp.max(rows), jnp.max(ci) + margin
    return jnp.maximum(worst_node, worst_int), jnp.where(worst_node >= worst_int, jnp.argmax(rows), -1)


def initial_guess(scenario: Scenario, margin: float = 0.1, n_grid: int = 48, margin_fraction: float = 0.5,
                  t_max: float = 200.0) -> InitialGuess:
    """The quintic motion at the shortest final time (on a geometric grid from 0.05 s to
    ``t_max``, refined by bisection) at which every constraint is <= -margin, the margin of a
    node row capped at ``margin_fraction`` times its slack at rest (``feasibility.py``; 1 =
    no cap: the fixed margin). The Newton-Euler terms of the path are evaluated once
    (``problem.time_scaling``): every trial final time costs only the constraint rows."""
    v1 = quintic_controls(scenario)
    if scenario.obstacles is not None and not scenario.path_following:
        v1 = detour_controls(scenario, v1, margin)
    y0 = start_state(scenario)
    # the roll-out's normalised states do not depend on t_e (its own, constant, column)
    s1 = rollout(y0, jnp.ones((), v1.dtype), v1, scenario.N)
    ts = time_scaling(scenario, s1)
    col = 3 * n_dof(scenario)

    rest = rest_feasibility(scenario, ts, margin, margin_fraction)
    if margin_fraction >= 1.0:  # the fixed margin
        node_margin = jnp.where(constraint_layout(scenario).mask(*POSITION_GROUPS), 0.0, margin)[None, :]
    else:
        node_margin = rest.margin

    def worst_at(t_e, margin_, node_margin_):
        return _worst(scenario, time_scaled_node_constraints(scenario, ts, t_e), s1.at[:, col].set(t_e), v1, margin_, node_margin_)

    def worst(t_e):
        return worst_at(t_e, margin, node_margin)[0]

    grid = jnp.geomspace(0.05, t_max, n_grid)
    vals = jax.vmap(worst)(grid)
    ok = vals <= 0.0
    # first index from which all later are feasible
    tail = jnp.flip(jnp.cumprod(jnp.flip(ok).astype(jnp.int32))).astype(bool)
    first = jnp.argmax(tail)
    feasible = jnp.any(tail)
    hi = grid[first]
    lo = jnp.where(first > 0, grid[jnp.maximum(first - 1, 0)], grid[0] * 0.5)

    def bisect(_, lh):
        lo_, hi_ = lh
        mid = jnp.sqrt(lo_ * hi_)
        good = worst(mid) <= 0.0
        return jnp.where(good, lo_, mid), jnp.where(good, mid, hi_)

    lo, hi = jax.lax.fori_loop(0, 12, bisect, (lo, hi))
    t_e = jnp.where(feasible, hi, grid[-1])
    worst_value, row = worst_at(t_e, 0.0, None)
    return InitialGuess(s1.at[:, col].set(t_e), v1, feasible, worst_value, row, rest)
