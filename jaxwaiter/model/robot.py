"""The ``Robot`` pytree: a serial arm as arrays.

Frames. Every link frame is MuJoCo's body frame of the body that carries the joint. For joint
``j`` with parent link ``p = parents[j]`` (``-1``: the world):

    X_j(q_j) = X_p @ T_fixed_j @ Trans(anchor_j) @ Joint(axis_j, q_j) @ Trans(-anchor_j)

with ``T_fixed_j = (link_pos[j], link_rot[j])`` the pose of link ``j`` in link ``p`` at
``q_j = 0``, ``Joint`` a rotation about ``axis_j`` (hinge) or a translation along it (slide),
and ``anchor_j`` a point of the joint axis in link ``j``'s frame. The EE link frame sits at
``(ee_pos, ee_rot)`` in the last link; the tray frame E at ``(tray_pos, tray_rot)`` in the EE
frame, z axis along the tray normal, pointing from the tray into the objects.

Static structure (hashable, never traced): names, joint types, axes, parents. Traced numbers:
fixed transforms, inertias, limits, friction, armature, gravity. Units: SI, radians.
"""

from __future__ import annotations

from typing import Any

import jax.numpy as jnp
import numpy as np

from .._pytree import pytree_dataclass, replace, static_field

HINGE = "hinge"
SLIDE = "slide"

LIMIT_FIELDS = ("q_min", "q_max", "qd_max", "qdd_max", "qddd_max", "tau_max")


@pytree_dataclass
class Robot:
    """A serial arm: static topology plus traced numbers (shapes use n = number of joints)."""

    link_pos: Any
    """[n, 3] origin of link j in its parent's frame at q_j = 0 (m)."""
    link_rot: Any
    """[n, 3, 3] orientation of link j in its parent's frame at q_j = 0."""
    joint_anchor: Any
    """[n, 3] a point on joint j's axis, in link j's frame (m)."""
    mass: Any
    """[n] mass of link j with every rigidly attached body lumped in (kg)."""
    com: Any
    """[n, 3] centre of mass of link j in link j's frame (m)."""
    inertia: Any
    """[n, 3, 3] rotational inertia of link j about its centre of mass, link axes (kg m^2)."""
    ee_pos: Any
    """[3] origin of the EE link in the last joint's link frame (m)."""
    ee_rot: Any
    """[3, 3] orientation of the EE link in the last joint's link frame."""
    tray_pos: Any
    """[3] origin of the tray frame E (on the tray surface) in the EE frame (m)."""
    tray_rot: Any
    """[3, 3] orientation of the tray frame E in the EE frame."""
    q_min: Any
    """[n] lower joint position limits (rad or m; -inf if none)."""
    q_max: Any
    """[n] upper joint position limits (rad or m; +inf if none)."""
    qd_max: Any
    """[n] joint speed limits (rad/s; +inf if none)."""
    qdd_max: Any
    """[n] joint acceleration limits (rad/s^2; +inf if none)."""
    qddd_max: Any
    """[n] joint jerk limits (rad/s^3; +inf if none)."""
    tau_max: Any
    """[n] motor torque limits (N m or N; +inf if none)."""
    damping: Any
    """[n] viscous joint friction d_j: torque d_j * qd_j (N m s/rad)."""
    coulomb: Any
    """[n] Coulomb joint friction c_j: torque c_j * tanh(qd_j / coulomb_eps) (N m)."""
    armature: Any
    """[n] rotor inertia reflected to the joint (kg m^2)."""
    coulomb_eps: Any
    """[] speed that smooths sign(qd) in the Coulomb friction (rad/s)."""
    gravity: Any
    """[3] gravity vector in the world frame (m/s^2)."""
    joint_names: tuple = static_field()
    """Joint names, base to tip."""
    link_names: tuple = static_field()
    """Name of the link (body) each joint moves."""
    joint_types: tuple = static_field()
    """'hinge' or 'slide' for each joint."""
    joint_axes: tuple = static_field()
    """Unit joint axis of each joint in its own link frame (static: part of the topology)."""
    parents: tuple = static_field()
    """Index of each joint's parent joint (-1: world)."""
    ee_link: str = static_field(default="")
    """Name of the EE link the tray is mounted on."""
    name: str = static_field(default="robot")
    """Model name."""
    source: str = static_field(default="")
    """Path of the robot file it was read from."""

    @property
    def n_joints(self) -> int:
        """Number of actuated joints n."""
        return len(self.joint_names)

    def limits(self) -> dict[str, np.ndarray]:
        """The joint limits as a dict of numpy arrays."""
        return {k: np.asarray(getattr(self, k)) for k in LIMIT_FIELDS}

    def with_limits(self, **limits: Any) -> "Robot":
        """A copy with some limits replaced (arrays of shape [n])."""
        from ..errors import field_error

        changes = {}
        for key, value in limits.items():
            if key not in LIMIT_FIELDS:
                raise field_error("limits", key, f"one of {LIMIT_FIELDS}")
            arr = np.asarray(value, dtype=float)
            if arr.shape != (self.n_joints,):
                raise field_error(
                    f"limits.{key}", value, f"an array of shape ({self.n_joints},), one per joint"
                )
            changes[key] = jnp.asarray(arr)
        return replace(self, **changes)
