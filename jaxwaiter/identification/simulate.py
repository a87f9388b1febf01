"""Synthetic identification data: a perturbed ("true") robot driven along a trajectory, its
inverse-dynamics torques plus Gaussian noise. For trying ``jaxwaiter identify`` and for the
closed-loop tests.

Notation: n joints, S samples.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from .._pytree import replace
from ..dynamics.inverse_dynamics import inverse_dynamics
from ..errors import field_error
from ..model.robot import Robot
from .data import Measurements
from .excitation import FourierTrajectory
from .regressor import map_states


def perturbed_robot(robot: Robot, rel: float = 0.1, seed: int = 0) -> Robot:
    """A physically consistent variant of ``robot``: masses, friction and armature scaled by
    1 + U(-rel, rel), centres of mass moved by up to rel * 0.05 m per axis, inertias about the
    COM scaled by 1 + U(-rel, rel) per link (so they stay positive definite)."""
    if not 0 <= rel < 1:
        raise field_error("perturbation", rel, "a relative size in [0, 1)")
    rng = np.random.default_rng(seed)
    n = robot.n_joints
    u = lambda *shape: jnp.asarray(rng.uniform(-1.0, 1.0, shape))
    return replace(
        robot,
        mass=robot.mass * (1 + rel * u(n)),
        com=robot.com + rel * 0.05 * u(n, 3),
        inertia=robot.inertia * (1 + rel * u(n, 1, 1)),
        damping=robot.damping * (1 + rel * u(n)),
        coulomb=robot.coulomb * (1 + rel * u(n)),
        armature=robot.armature * (1 + rel * u(n)),
    )


@jax.jit
def _torques(robot, q, qd, qdd):
    return jax.vmap(inverse_dynamics, in_axes=(None, 0, 0, 0))(robot, q, qd, qdd)


def simulate_measurements(
    robot: Robot,
    trajectory: FourierTrajectory,
    *,
    rate_hz: float = 100.0,
    periods: int = 1,
    tau_noise=0.0,
    q_noise: float = 0.0,
    seed: int = 0,
) -> Measurements:
    """Sample ``trajectory`` at ``rate_hz`` over ``periods`` periods (end point included) and
    return q, qd, qdd and the torques of ``robot`` with N(0, tau_noise_j^2) noise added
    (``tau_noise`` a scalar or [n], N m) and N(0, q_noise^2) on q (rad)."""
    if not rate_hz > 0:
        raise field_error("rate_hz", rate_hz, "a sampling rate > 0 Hz")
    S = round(periods * trajectory.period * rate_hz) + 1
    t = np.arange(S) / rate_hz
    q, qd, qdd, _ = (np.asarray(x) for x in trajectory.sample(t))
    tau = map_states(_torques, robot, q, qd, qdd)
    rng = np.random.default_rng(seed)
    noise = np.broadcast_to(np.asarray(tau_noise, float), (robot.n_joints,))
    tau = tau + rng.standard_normal(tau.shape) * noise[None, :]
    qm = q + rng.standard_normal(q.shape) * q_noise
    return Measurements(time=t, q=qm, tau=tau, qd=qd, qdd=qdd, source="simulated")
