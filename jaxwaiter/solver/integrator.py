"""The discrete triple integrator of the problem: node states from controls (the roll-out), and
the rest-to-rest controls that reach the goal exactly (the quintic profile, the projection onto
the goal).

Shapes as in ``jaxwaiter.problem``: node states [N+1, 3n+1] (q, q', q'' in normalised time and
t_e), controls v [N, n] (the normalised jerk of each interval).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from ..problem import goal_state, integrator_matrices, n_dof, start_state
from ..scenario.scenario import Scenario


def rollout(y0, t_e, v, N: int):
    """Node states [N+1, 3n+1] from the start y0 [3n], final time t_e and controls v [N, n]."""
    n = v.shape[1]
    a, b = integrator_matrices(n, N, dtype=v.dtype)
    s0 = jnp.concatenate([y0, jnp.reshape(t_e, (1,))])

    def step(s, vk):
        s1 = a @ s + b @ vk
        return s1, s1

    _, ss = jax.lax.scan(step, s0, v)
    return jnp.concatenate([s0[None], ss], axis=0)


def quintic_controls(scenario: Scenario):
    """Controls v [N, n] of the discrete profile closest to the quintic that reaches the goal
    exactly (rest to rest)."""
    n, N = n_dof(scenario), scenario.N
    tau = (jnp.arange(N) + 0.5) / N
    p3 = 60.0 - 360.0 * tau + 360.0 * tau**2
    dq = (goal_state(scenario) - start_state(scenario))[:n]
    return project_to_goal(scenario, p3[:, None] * dq[None, :])


def project_to_goal(scenario: Scenario, v):
    """The controls v [N, n] corrected by the least change that makes the rest-to-rest roll-out
    from the start end exactly at the goal at rest."""
    n, N = n_dof(scenario), scenario.N
    y0, yg = start_state(scenario), goal_state(scenario)

    def end(vv):
        return rollout(y0, jnp.ones(()), vv, N)[-1, : 3 * n]

    # per joint, the end state is linear in that joint's controls: project onto G v = r
    g_map = jax.jacfwd(lambda w: rollout(jnp.zeros(3), jnp.ones(()), w[:, None], N)[-1, :3])(jnp.zeros(N))
    resid = (yg - end(v)).reshape(3, n)  # rows: q, q', q''
    corr = g_map.T @ jnp.linalg.solve(g_map @ g_map.T, resid)  # [N, n]
    return v + corr


__all__ = ["project_to_goal", "quintic_controls", "rollout"]
