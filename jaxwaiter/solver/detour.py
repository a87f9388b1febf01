"""A detour of the initial guess around the obstacles.

The quintic joint-space line from start to goal may pass through an obstacle, and the interior
point method needs a strictly feasible start. The detour adds a bump to the line,

    q(tau) = line(tau) + 64 tau^3 (1 - tau)^3 delta,

which passes through line(1/2) + delta at mid-time and leaves the start and the goal at rest
(value, speed and acceleration of the bump are zero at both ends). The candidates delta are
the straight line itself (delta = 0), every joint alone and every pair of joints moved by
+-``DETOUR_STEPS`` (rad, or m for a slide joint). A candidate's score is its largest
clearance row (at the nodes and half-steps) or joint-position row (kinematics only: it does not
depend on the final time); the guess is the smallest detour (|delta|) whose score is at most -2 ``margin``, else the one of
the smallest score (then the initial guess reports the clearance row it violates)."""

from __future__ import annotations

import itertools

import jax
import jax.numpy as jnp
import numpy as np

from ..dynamics.clearance import node_clearance_rows
from ..problem import start_state
from ..scenario.scenario import Scenario
from .integrator import project_to_goal, rollout

DETOUR_STEPS = (0.25, 0.5, 0.75, 1.0, 1.25)
"""Sizes of the detour candidates' joint offsets at mid-time (rad, or m for a slide joint)."""


def detour_offsets(n: int) -> np.ndarray:
    """[C, n] the candidate offsets delta at mid-time: zero first, then single joints, then pairs."""
    rows = [np.zeros(n)]
    for a in DETOUR_STEPS:
        for j in range(n):
            for sgn in (1.0, -1.0):
                rows.append(np.eye(n)[j] * sgn * a)
    for a in DETOUR_STEPS:
        for i, j in itertools.combinations(range(n), 2):
            for si, sj in itertools.product((1.0, -1.0), repeat=2):
                d = np.zeros(n)
                d[i], d[j] = si * a, sj * a
                rows.append(d)
    return np.asarray(rows)


def _bump_jerk(N: int):
    """[N] third tau-derivative of 64 tau^3 (1 - tau)^3 at the interval midpoints."""
    tau = (jnp.arange(N) + 0.5) / N
    return 64.0 * (6.0 - 72.0 * tau + 180.0 * tau**2 - 120.0 * tau**3)


def path_score(scenario: Scenario, s):
    """[] largest clearance or joint-position row of the normalised node states s [N+1, 3n+1]
    (the clearance rows' half steps do not depend on the final time: h qd = q' / N)."""
    robot, n = scenario.robot, scenario.robot.n_joints
    q, qp, qpp = s[:, :n], s[:, n : 2 * n], s[:, 2 * n : 3 * n]
    q_min, q_max = robot.q_min[None, :], robot.q_max[None, :]
    rng = jnp.where(jnp.isfinite(q_max - q_min), q_max - q_min, 1.0)
    hi = jnp.where(jnp.isfinite(q_max), (q - q_max) / rng, -1.0)
    lo = jnp.where(jnp.isfinite(q_min), (q_min - q) / rng, -1.0)
    clear = jax.vmap(lambda x, xp, xpp: node_clearance_rows(scenario, x, xp, xpp, 1.0))(q, qp, qpp)
    return jnp.maximum(jnp.max(jnp.maximum(hi, lo)), jnp.max(clear))


def detour_controls(scenario: Scenario, v_line, margin):
    """Controls [N, n] of the chosen detour (module doc) of the line's controls ``v_line`` [N, n]."""

    n, N = scenario.robot.n_joints, scenario.N
    deltas = jnp.asarray(detour_offsets(n), dtype=v_line.dtype)
    bump = _bump_jerk(N).astype(v_line.dtype)
    y0 = start_state(scenario)

    def candidate(delta):
        v = project_to_goal(scenario, v_line + bump[:, None] * delta[None, :])
        return v, path_score(scenario, rollout(y0, jnp.ones((), v.dtype), v, N))

    vs, scores = jax.vmap(candidate)(deltas)
    size = jnp.linalg.norm(deltas, axis=1)
    good = scores <= -2.0 * margin
    best = jnp.where(jnp.any(good), jnp.argmin(jnp.where(good, size, jnp.inf)), jnp.argmin(scores))
    return vs[best]
