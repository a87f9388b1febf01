"""Forward kinematics: poses of all links and of the tray frame, motion of tray-fixed points,
and Jacobians. All functions are pure JAX (jit, vmap, grad); see the package notation."""

from __future__ import annotations

from typing import Any, NamedTuple

import jax.numpy as jnp

from ..model.robot import HINGE, Robot
from .spatial import axis_angle, cross_motion, point_acceleration, point_velocity


class Poses(NamedTuple):
    """World poses of the n links: ``rot`` [n, 3, 3], ``pos`` [n, 3]."""

    rot: Any
    pos: Any


class Pose(NamedTuple):
    """A single frame's world pose: ``rot`` [3, 3], ``pos`` [3]."""

    rot: Any
    pos: Any


class LinkMotion(NamedTuple):
    """Link poses, joint motion axes and spatial motion of every link (world coordinates).

    ``axes`` [n, 6] is each joint's spatial motion axis S_j; ``vel`` and ``acc`` [n, 6] are
    the links' spatial velocities and accelerations (acc includes ``base_acc``)."""

    poses: Poses
    axes: Any
    vel: Any
    acc: Any


class FrameMotion(NamedTuple):
    """Pose and motion of a body frame: ``rot`` [3, 3], ``pos`` [3], angular ``omega`` and
    ``alpha`` [3], and the classical velocity ``vel`` and acceleration ``acc`` [3] of its
    origin (world frame)."""

    rot: Any
    pos: Any
    omega: Any
    alpha: Any
    vel: Any
    acc: Any


class Jacobian(NamedTuple):
    """Geometric Jacobian of a point: ``pos`` [3, n] maps qd to its velocity, ``rot`` [3, n] to
    the angular velocity of its body (world frame)."""

    pos: Any
    rot: Any


def _joint_local(robot: Robot, i: int, qi):
    """Pose of link i in its parent's frame at joint value qi."""
    axis = jnp.asarray(robot.joint_axes[i])
    a = robot.joint_anchor[i]
    if robot.joint_types[i] == HINGE:
        rj = axis_angle(axis, qi)
        p = robot.link_pos[i] + robot.link_rot[i] @ (a - rj @ a)
        return robot.link_rot[i] @ rj, p
    return robot.link_rot[i], robot.link_pos[i] + robot.link_rot[i] @ (axis * qi)


def link_poses(robot: Robot, q) -> Poses:
    """World poses of all links at joint positions q [n]."""
    rots, poss = [], []
    for i in range(robot.n_joints):
        r_loc, p_loc = _joint_local(robot, i, q[i])
        par = robot.parents[i]
        if par < 0:
            r, p = r_loc, p_loc
        else:
            r, p = rots[par] @ r_loc, poss[par] + rots[par] @ p_loc
        rots.append(r)
        poss.append(p)
    return Poses(jnp.stack(rots), jnp.stack(poss))


def ee_pose(robot: Robot, q) -> Pose:
    """World pose of the EE link (the flange the tray is mounted on)."""
    poses = link_poses(robot, q)
    r, p = poses.rot[-1], poses.pos[-1]
    return Pose(r @ robot.ee_rot, p + r @ robot.ee_pos)


def _tray_in_last_link(robot: Robot):
    rot = robot.ee_rot @ robot.tray_rot
    pos = robot.ee_pos + robot.ee_rot @ robot.tray_pos
    return rot, pos


def tray_pose(robot: Robot, q) -> Pose:
    """World pose of the tray frame E."""
    poses = link_poses(robot, q)
    r_loc, p_loc = _tray_in_last_link(robot)
    return Pose(poses.rot[-1] @ r_loc, poses.pos[-1] + poses.rot[-1] @ p_loc)


def joint_axes_world(robot: Robot, poses: Poses):
    """[n, 6] spatial motion axis of every joint in world coordinates."""
    cols = []
    for i in range(robot.n_joints):
        z = poses.rot[i] @ jnp.asarray(robot.joint_axes[i])
        if robot.joint_types[i] == HINGE:
            c = poses.pos[i] + poses.rot[i] @ robot.joint_anchor[i]
            cols.append(jnp.concatenate([z, jnp.cross(c, z)]))
        else:
            cols.append(jnp.concatenate([jnp.zeros(3), z]))
    return jnp.stack(cols)


def link_motion(robot: Robot, q, qd, qdd, base_acc=None) -> LinkMotion:
    """Spatial velocity and acceleration of every link (forward pass of Newton-Euler).

    ``base_acc`` [6] is added to every acceleration (use (0, -g) for gravity)."""
    poses = link_poses(robot, q)
    s = joint_axes_world(robot, poses)
    zero = jnp.zeros(6, dtype=s.dtype)
    a0 = zero if base_acc is None else base_acc
    vels, accs = [], []
    for i in range(robot.n_joints):
        par = robot.parents[i]
        vp, ap = (zero, a0) if par < 0 else (vels[par], accs[par])
        v = vp + s[i] * qd[i]
        a = ap + s[i] * qdd[i] + cross_motion(v, s[i] * qd[i])
        vels.append(v)
        accs.append(a)
    return LinkMotion(poses, s, jnp.stack(vels), jnp.stack(accs))


def tray_motion(robot: Robot, q, qd, qdd) -> FrameMotion:
    """Pose, angular velocity / acceleration and origin velocity / acceleration of tray E."""
    lm = link_motion(robot, q, qd, qdd)
    r_loc, p_loc = _tray_in_last_link(robot)
    r = lm.poses.rot[-1] @ r_loc
    p = lm.poses.pos[-1] + lm.poses.rot[-1] @ p_loc
    v, a = lm.vel[-1], lm.acc[-1]
    return FrameMotion(r, p, v[:3], a[:3], point_velocity(v, p), point_acceleration(v, a, p))


class PointMotion(NamedTuple):
    """World position ``pos``, velocity ``vel`` and acceleration ``acc`` [3] of a point."""

    pos: Any
    vel: Any
    acc: Any


def tray_point_motion(robot: Robot, q, qd, qdd, r_E) -> PointMotion:
    """Position, velocity and acceleration (world) of the point r_E [3] fixed in tray frame E."""
    lm = link_motion(robot, q, qd, qdd)
    r_loc, p_loc = _tray_in_last_link(robot)
    p = lm.poses.pos[-1] + lm.poses.rot[-1] @ (p_loc + r_loc @ r_E)
    v, a = lm.vel[-1], lm.acc[-1]
    return PointMotion(p, point_velocity(v, p), point_acceleration(v, a, p))


def link_point_jacobian(robot: Robot, q, link: int, r_link) -> Jacobian:
    """Jacobian of the point r_link [3] fixed in link ``link`` (its own frame)."""
    poses = link_poses(robot, q)
    s = joint_axes_world(robot, poses)
    p = poses.pos[link] + poses.rot[link] @ r_link
    ancestors = set()
    j = link
    while j >= 0:
        ancestors.add(j)
        j = robot.parents[j]
    mask = jnp.asarray([1.0 if i in ancestors else 0.0 for i in range(robot.n_joints)])
    jpos = (s[:, 3:] + jnp.cross(s[:, :3], p)) * mask[:, None]
    jrot = s[:, :3] * mask[:, None]
    return Jacobian(jpos.T, jrot.T)


def tray_jacobian(robot: Robot, q, r_E=None) -> Jacobian:
    """Jacobian of the point r_E [3] (default: origin) of tray frame E."""
    r_loc, p_loc = _tray_in_last_link(robot)
    r_E = jnp.zeros(3) if r_E is None else r_E
    return link_point_jacobian(robot, q, robot.n_joints - 1, p_loc + r_loc @ r_E)


__all__ = [
    "Poses",
    "Pose",
    "LinkMotion",
    "FrameMotion",
    "PointMotion",
    "Jacobian",
    "link_poses",
    "ee_pose",
    "tray_pose",
    "joint_axes_world",
    "link_motion",
    "tray_motion",
    "tray_point_motion",
    "link_point_jacobian",
    "tray_jacobian",
]

