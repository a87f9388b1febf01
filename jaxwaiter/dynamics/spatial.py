"""Spatial (6-D) vector algebra in world coordinates, and small rotation helpers."""

from __future__ import annotations

import jax.numpy as jnp


def skew(v):
    """[3] -> [3, 3] cross-product matrix: skew(a) @ b = a x b."""
    z = jnp.zeros_like(v[..., 0])
    return jnp.stack(
        [
            jnp.stack([z, -v[..., 2], v[..., 1]], -1),
            jnp.stack([v[..., 2], z, -v[..., 0]], -1),
            jnp.stack([-v[..., 1], v[..., 0], z], -1),
        ],
        -2,
    )


def axis_angle(axis, angle):
    """Rotation matrix about unit ``axis`` [3] by ``angle`` (rad), Rodrigues' formula."""
    k = skew(axis)
    return jnp.eye(3) + jnp.sin(angle) * k + (1.0 - jnp.cos(angle)) * (k @ k)


def cross_motion(v, m):
    """Spatial cross product v x m for motion vectors, both (omega, v_O)."""
    w, vo = v[:3], v[3:]
    return jnp.concatenate([jnp.cross(w, m[:3]), jnp.cross(w, m[3:]) + jnp.cross(vo, m[:3])])


def cross_force(v, f):
    """Spatial cross product v x* f of a motion vector and a force vector (n_O, f)."""
    w, vo = v[:3], v[3:]
    return jnp.concatenate([jnp.cross(w, f[:3]) + jnp.cross(vo, f[3:]), jnp.cross(w, f[3:])])


def spatial_inertia(mass, com, inertia_com):
    """[6, 6] spatial inertia about the world origin of a body with ``mass``, centre of mass
    ``com`` [3] and rotational inertia ``inertia_com`` [3, 3] about it, all in world axes."""
    cx = skew(com)
    top = jnp.concatenate([inertia_com - mass * cx @ cx, mass * cx], axis=1)
    bot = jnp.concatenate([-mass * cx, mass * jnp.eye(3)], axis=1)
    return jnp.concatenate([top, bot], axis=0)


def point_velocity(v, p):
    """Velocity of the body point at world position ``p`` for spatial velocity ``v``."""
    return v[3:] + jnp.cross(v[:3], p)


def point_acceleration(v, a, p):
    """Classical acceleration of the body point at ``p`` for spatial velocity ``v`` and
    spatial acceleration ``a``: a_O + alpha x p + omega x v_p."""
    return a[3:] + jnp.cross(a[:3], p) + jnp.cross(v[:3], point_velocity(v, p))


def cardan_to_matrix(angles):
    """Cardan angles (x-y'-z'', intrinsic): R = Rx(a0) Ry(a1) Rz(a2)."""
    a0, a1, a2 = angles[0], angles[1], angles[2]
    ex, ey, ez = jnp.eye(3)
    return axis_angle(ex, a0) @ axis_angle(ey, a1) @ axis_angle(ez, a2)


def matrix_to_cardan(R):
    """Inverse of ``cardan_to_matrix`` (valid away from a1 = +-pi/2)."""
    a1 = jnp.arcsin(jnp.clip(R[0, 2], -1.0, 1.0))
    a0 = jnp.arctan2(-R[1, 2], R[2, 2])
    a2 = jnp.arctan2(-R[0, 1], R[0, 0])
    return jnp.stack([a0, a1, a2])


def rotation_log(R):
    """Rotation vector (axis * angle) of ``R``, smooth near the identity."""
    w = jnp.stack([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]]) / 2.0
    s = jnp.linalg.norm(w)
    c = (jnp.trace(R) - 1.0) / 2.0
    angle = jnp.arctan2(s, c)
    scale = jnp.where(s > 1e-9, angle / jnp.where(s > 1e-9, s, 1.0), 1.0 + s * s / 6.0)
    return w * scale
