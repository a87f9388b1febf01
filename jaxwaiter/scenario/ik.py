"""Inverse kinematics of the tray frame in JAX: damped least squares on the pose error,
inside the joint limits. Used by the scenario loader to turn an EE position and Cardan angles
into joint values."""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from ..dynamics.kinematics import tray_jacobian, tray_pose
from ..dynamics.spatial import rotation_log
from ..model.robot import Robot


class IKResult(NamedTuple):
    """``q`` [n] joint values, ``position_error`` (m) and ``rotation_error`` (rad) at q,
    ``iterations`` used."""

    q: Any
    position_error: Any
    rotation_error: Any
    iterations: Any


def pose_error(robot: Robot, q, position, rot):
    """[6] (position error, rotation vector error) of the tray frame, world frame."""
    pose = tray_pose(robot, q)
    return jnp.concatenate([position - pose.pos, rotation_log(rot @ pose.rot.T)])


@jax.jit
def inverse_kinematics(robot: Robot, position, rot, q_guess, damping: float = 1e-6, max_iter: int = 200) -> IKResult:
    """Joint values that put the tray frame E at ``position`` [3] with orientation ``rot``
    [3, 3], starting from ``q_guess`` [n]; joints are kept inside [q_min, q_max]."""
    lo = jnp.where(jnp.isfinite(robot.q_min), robot.q_min, -1e9)
    hi = jnp.where(jnp.isfinite(robot.q_max), robot.q_max, 1e9)

    def body(carry):
        q, it = carry
        e = pose_error(robot, q, position, rot)
        jac = tray_jacobian(robot, q)
        j = jnp.concatenate([jac.pos, jac.rot], axis=0)
        dq = j.T @ jnp.linalg.solve(j @ j.T + damping * jnp.eye(6), e)
        step = jnp.minimum(1.0, 0.5 / jnp.maximum(jnp.max(jnp.abs(dq)), 1e-12))
        return jnp.clip(q + step * dq, lo, hi), it + 1

    def cond(carry):
        q, it = carry
        return (jnp.max(jnp.abs(pose_error(robot, q, position, rot))) > 1e-12) & (it < max_iter)

    q, it = jax.lax.while_loop(cond, body, (jnp.clip(q_guess, lo, hi), 0))
    e = pose_error(robot, q, position, rot)
    return IKResult(q, jnp.linalg.norm(e[:3]), jnp.linalg.norm(e[3:]), it)
