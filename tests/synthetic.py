"""A synthetic ``Solution`` for tests that only read a solution's arrays (figures, animation):
a smooth rest-to-rest motion q0 -> qe of a scenario with its exact torques and cup wrenches,
no solver compile."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from jaxwaiter.problem import torques_and_wrenches
from jaxwaiter.solver.types import Multipliers
from jaxwaiter.solver.solution import Solution


def smooth_motion(scenario, t_e: float, N: int):
    """(time, q, qd, qdd, u) of the triple integrator whose jerk u on each of the N intervals is
    the mean jerk of the quintic rest-to-rest motion q0 -> qe in t_e: the nodes are integrated
    exactly from q0, so that the piecewise-cubic q(t) is continuous (ends near qe at rest)."""
    time = np.linspace(0.0, t_e, N + 1)
    s = time / t_e
    dq = np.asarray(scenario.qe, dtype=float) - np.asarray(scenario.q0, dtype=float)
    ddp = (60 * s - 180 * s**2 + 120 * s**3) / t_e**2
    h = t_e / N
    u = np.diff(ddp[:, None] * dq, axis=0) / h
    q, qd, qdd = (np.zeros((N + 1, len(dq))) for _ in range(3))
    q[0] = np.asarray(scenario.q0, dtype=float)
    for k in range(N):
        q[k + 1] = q[k] + h * qd[k] + h * h / 2 * qdd[k] + h**3 / 6 * u[k]
        qd[k + 1] = qd[k] + h * qdd[k] + h * h / 2 * u[k]
        qdd[k + 1] = qdd[k] + h * u[k]
    return time, q, qd, qdd, u


def synthetic_solution(scenario, t_e: float = 1.5, N: int = 20) -> Solution:
    """A converged-looking ``Solution`` of the quintic motion (margins and multipliers zero)."""
    time, q, qd, qdd, u = smooth_motion(scenario, t_e, N)
    tau, wrench = jax.vmap(lambda a, b, c: torques_and_wrenches(scenario, a, b, c))(jnp.asarray(q), jnp.asarray(qd), jnp.asarray(qdd))
    n = q.shape[1]
    z = lambda *shape: jnp.zeros(shape)
    return Solution(
        status=jnp.asarray(0), t_e=jnp.asarray(t_e), time=jnp.asarray(time), q=jnp.asarray(q), qd=jnp.asarray(qd),
        qdd=jnp.asarray(qdd), u=jnp.asarray(u), tau=tau, wrench=wrench, node_margins=z(N + 1, 1), jerk_margins=z(N, 2 * n),
        terminal_residual=z(3 * n), multipliers=Multipliers(z(N + 1, 1), z(N, 2 * n), z(3 * n)), objective=jnp.asarray(t_e),
        max_violation=jnp.asarray(0.0), max_violation_fine=jnp.asarray(0.0), kkt=jnp.asarray(0.0),
        stationarity=jnp.asarray(0.0), complementarity=jnp.asarray(0.0), outer_iterations=jnp.asarray(1),
        inner_iterations=jnp.asarray(1), rho=jnp.asarray(1.0), s=z(N + 1, 3 * n + 1), v=z(N, n), compile_time=0.0,
        solve_time=0.0, constraint_names=("synthetic:all",), joint_names=tuple(scenario.robot.joint_names),
        cup_names=tuple(scenario.cup_names),
    )
