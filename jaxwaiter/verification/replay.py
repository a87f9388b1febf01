"""Replay of a solved trajectory in the verification scene: tray references, patch wrenches.

Shapes (B cases, n joints, k cups, N intervals, T simulation steps):
  Trajectory: time [N+1], q/qd/qdd [N+1, n], u [N, n] (jerk, constant per interval)
  Cases:      mu [B, k], mass [B, k], position [B, k, 2], scale [B]
  tray poses  R [T+1, 3, 3], o [T+1, 3] (world <- E) at the step times t_j = j dt
  wrenches    [T, k, 6] world force and torque applied to each tray patch per step
  qpos0       [B, nq]

Timeline of one case (simulation time t): the tray holds its pose at q0 for ``settle`` s (the
cups settle into the soft contact), then the trajectory plays time-scaled by ``scale``
(q_s(t') = q(scale t'), so scale > 1 is faster), then the tray holds qe; the run lasts
settle + max(t_e / scale) + ``tail`` so that every case gets at least ``tail`` (0.5 s) after
its own end.

How the tray follows q(t): kinematically exact. The joint reference is the exact polynomial of
the triple integrator (piecewise-constant jerk); the tray pose is jaxwaiter's forward kinematics
of it. Each patch (scene.py) gets the force and torque for which MuJoCo's semi-implicit Euler
step lands exactly on the next reference pose: v_{j+1} = (x_{j+1} - x_j) / dt, angular velocity
log(R_j^T R_{j+1}) / dt in the body frame (MuJoCo's free-joint convention; the quaternion is
integrated exactly), the isotropic patch inertia has no gyroscopic torque, and the cup's own
rigid-body wrench is added so that its reaction leaves the patch on its path (the remainder,
while a cup slips, accelerates the 10 kg patch by at most mu m g / 10 kg, 0.06 m/s^2 for the paper's cups). The robot arm is not
simulated: the cups only feel the tray (see scene.py for why a tray carried by MuJoCo's joints
would bias the friction).
"""

from __future__ import annotations

from functools import partial
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from .._pytree import pytree_dataclass, replace


@pytree_dataclass
class Trajectory:
    """A joint trajectory of the triple integrator (nodes plus piecewise-constant jerk)."""

    time: Any
    """[N+1] node times (s), uniform, time[0] = 0."""
    q: Any
    """[N+1, n] joint positions at the nodes (rad)."""
    qd: Any
    """[N+1, n] joint speeds at the nodes (rad/s)."""
    qdd: Any
    """[N+1, n] joint accelerations at the nodes (rad/s^2)."""
    u: Any
    """[N, n] joint jerk on each interval (rad/s^3)."""


@pytree_dataclass
class Cases:
    """The B simulated cases of one batched verification."""

    mu: Any
    """[B, k] simulated friction coefficient of each cup (-)."""
    mass: Any
    """[B, k] simulated mass of each cup (kg); inertia scales with it."""
    position: Any
    """[B, k, 2] footprint centre of each cup on the tray, frame E (m)."""
    scale: Any
    """[B] time scaling of the trajectory (> 1: played faster, duration t_e / scale)."""

    @property
    def n_cases(self) -> int:
        """Number of cases B."""
        return int(np.shape(self.scale)[0])


def trajectory_from_solution(sol) -> Trajectory:
    """The joint trajectory of a ``Solution``."""
    f = lambda x: jnp.asarray(np.asarray(x, dtype=float))
    return Trajectory(f(sol.time), f(sol.q), f(sol.qd), f(sol.qdd), f(sol.u))


def sample(traj: Trajectory, t):
    """(q, qd, qdd) [n] at trajectory time t (clipped to [0, t_e]: rest at q0 before, qe after)."""
    n_int = traj.u.shape[0]
    h = traj.time[-1] / n_int
    tc = jnp.clip(t, 0.0, traj.time[-1])
    k = jnp.clip(jnp.floor(tc / h).astype(jnp.int32), 0, n_int - 1)
    d = tc - k * h
    q0, v0, a0, j = traj.q[k], traj.qd[k], traj.qdd[k], traj.u[k]
    q = q0 + d * v0 + d * d / 2 * a0 + d**3 / 6 * j
    qd = v0 + d * a0 + d * d / 2 * j
    qdd = a0 + d * j
    inside = jnp.logical_and(t > 0.0, t < traj.time[-1])
    return q, jnp.where(inside, qd, 0.0), jnp.where(inside, qdd, 0.0)


def case_cups(scenario, cases: Cases, b):
    """The scenario's cups with case b's masses (inertia scaled alike) and positions."""
    c = scenario.cups
    factor = cases.mass[b] / c.mass
    return replace(c, mass=cases.mass[b], position=cases.position[b], inertia=c.inertia * factor[:, None, None])


def reference(traj: Trajectory, scale, t, settle: float):
    """Scaled joint reference (q, qd, qdd) [n] at simulation time t."""
    q, qd, qdd = sample(traj, scale * (t - settle))
    return q, scale * qd, scale * scale * qdd


def n_steps(traj: Trajectory, cases: Cases, dt: float, settle: float, tail: float) -> int:
    """Steps T of a batched run: settle + the longest scaled trajectory + tail."""
    t_e = float(np.asarray(traj.time)[-1])
    return int(np.ceil((settle + t_e / float(np.min(np.asarray(cases.scale))) + tail) / dt))


def tray_reference_pose(robot, traj: Trajectory, scale, t, settle: float):
    """(R_E [3, 3], o_E [3]) of the tray at simulation time t."""
    from ..dynamics.kinematics import tray_pose

    pose = tray_pose(robot, reference(traj, scale, t, settle)[0])
    return pose.rot, pose.pos


def patch_origins(rot, pos, cups):
    """[..., k, 3] world origin of each patch (its cup's rest centre of mass) for tray poses
    rot [..., 3, 3], pos [..., 3]."""
    com = jnp.concatenate([cups.position, cups.com_height[:, None]], axis=-1)  # [k, 3]
    return pos[..., None, :] + jnp.einsum("...ij,kj->...ki", rot, com)


def _rotvec(r):
    """Rotation vector [3] of a rotation matrix near the identity (|angle| < pi / 2)."""
    w = 0.5 * jnp.sqrt(jnp.maximum(1.0 + jnp.trace(r), 1e-12))
    v = jnp.stack([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]]) / (4.0 * w)
    s = jnp.linalg.norm(v)
    factor = jnp.where(s > 1e-12, 2.0 * jnp.arctan2(s, w) / jnp.where(s > 1e-12, s, 1.0), 2.0 / w)
    return v * factor


def patch_wrench(rot3, x3, cups, dt: float, gravity, patch_mass: float, patch_inertia: float):
    """[k, 6] world force and torque on each patch for the step j -> j+1, from the tray
    rotations rot3 [3, 3, 3] and patch origins x3 [3, k, 3] at steps j-1, j, j+1."""
    v0 = (x3[1] - x3[0]) / dt
    v1 = (x3[2] - x3[1]) / dt
    acc = (v1 - v0) / dt  # [k, 3]
    w0 = _rotvec(rot3[0].T @ rot3[1]) / dt
    w1 = _rotvec(rot3[1].T @ rot3[2]) / dt
    alpha_w = rot3[1] @ ((w1 - w0) / dt)
    omega_w = rot3[1] @ w1
    force = (patch_mass + cups.mass[:, None]) * (acc - gravity[None, :])
    i_w = jnp.einsum("ij,kjl,ml->kim", rot3[1], cups.inertia, rot3[1])  # cups' inertia, world axes
    iw_alpha = jnp.einsum("kij,j->ki", i_w, alpha_w)
    iw_omega = jnp.einsum("kij,j->ki", i_w, omega_w)
    torque = patch_inertia * alpha_w[None, :] + iw_alpha + jnp.cross(omega_w[None, :], iw_omega)
    return jnp.concatenate([force, torque], axis=-1)


_CHUNK = 256
"""Time samples per compiled chunk of reference poses (one compilation per robot structure)."""


@partial(jax.jit, static_argnames=("settle",))
def _pose_chunk(robot, traj, scale, t, settle):
    return jax.vmap(lambda tt: tray_reference_pose(robot, traj, scale, tt, settle))(t)


def tray_reference_poses(robot, traj: Trajectory, scale: float, t: np.ndarray, settle: float):
    """(R [S, 3, 3], o [S, 3]) tray reference poses at the simulation times t [S] (float64)."""
    S = len(t)
    pad = np.concatenate([t, np.full((-S) % _CHUNK, t[-1])])
    out_r, out_o = [], []
    for c in range(0, len(pad), _CHUNK):
        r, o = _pose_chunk(robot, traj, jnp.asarray(scale, dtype=jnp.float64), jnp.asarray(pad[c : c + _CHUNK]), settle)
        out_r.append(np.asarray(r))
        out_o.append(np.asarray(o))
    return np.concatenate(out_r)[:S], np.concatenate(out_o)[:S]


def _wrench_series(rot, x, cups, gravity, dt, patch_mass, patch_inertia):
    """[T, k, 6] patch wrenches from poses at T+1 steps (step -1 = step 0: at rest before)."""
    rot_p = jnp.concatenate([rot[:1], rot], axis=0)
    x_p = jnp.concatenate([x[:1], x], axis=0)
    r3 = jnp.stack([rot_p[:-2], rot_p[1:-1], rot_p[2:]])
    x3 = jnp.stack([x_p[:-2], x_p[1:-1], x_p[2:]])
    return jax.vmap(lambda r, x: patch_wrench(r, x, cups, dt, gravity, patch_mass, patch_inertia), in_axes=(1, 1))(r3, x3)


def case_controls(scene, scenario, traj: Trajectory, cases: Cases, b: int, T: int, settle: float) -> np.ndarray:
    """[T, k, 6] patch wrenches of case b for T steps (numpy, float64)."""
    dt = scene.params.timestep
    t = np.arange(T + 1) * dt
    rot, pos = tray_reference_poses(scenario.robot, traj, float(np.asarray(cases.scale)[b]), t, settle)
    cups = case_cups(scenario, jax.tree_util.tree_map(jnp.asarray, cases), b)
    x = np.asarray(patch_origins(jnp.asarray(rot), jnp.asarray(pos), cups))
    w = _wrench_series(
        jnp.asarray(rot), jnp.asarray(x), cups, jnp.asarray(scenario.robot.gravity), dt, scene.params.patch_mass,
        scene.params.patch_inertia,
    )
    return np.asarray(w)


def xfrc_controls(scene, wrenches: np.ndarray) -> np.ndarray:
    """[..., nbody * 6] xfrc_applied control vectors from patch wrenches [..., k, 6]."""
    nb = scene.model.nbody
    out = np.zeros(wrenches.shape[:-2] + (nb, 6))
    out[..., scene.patch_body, :] = wrenches
    return out.reshape(wrenches.shape[:-2] + (nb * 6,))


def initial_qpos(scene, scenario, cases: Cases) -> np.ndarray:
    """[B, nq] qpos at t = 0: every patch at the tray pose at q0, every cup's centre of mass on
    its patch's origin (footprint on the tray at the case's position)."""
    import mujoco

    from ..dynamics.kinematics import tray_pose

    pose = tray_pose(scenario.robot, scenario.q0)
    r_e, o_e = np.asarray(pose.rot), np.asarray(pose.pos)
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, r_e.flatten())
    B = cases.n_cases
    qpos = np.repeat(np.asarray(scene.model.qpos0, dtype=float)[None], B, axis=0)
    h_c = np.asarray(scenario.cups.com_height, dtype=float)
    pos = np.asarray(cases.position, dtype=float)
    for i in range(scenario.n_cups):
        com = np.concatenate([pos[:, i], np.full((B, 1), h_c[i])], axis=1)
        for adr in (scene.cup_qpos[i], scene.patch_qpos[i]):
            qpos[:, adr : adr + 3] = o_e + com @ r_e.T
            qpos[:, adr + 3 : adr + 7] = quat
    return qpos


def case_model_fields(scene, scenario, cases: Cases) -> dict[str, np.ndarray]:
    """Model arrays that differ per case, with a leading axis B: geom_friction (mu on the cup
    spheres), body_mass, body_inertia and body_invweight0 (mass scaling of each cup)."""
    m = scene.model
    B = cases.n_cases
    fric = np.repeat(np.asarray(m.geom_friction)[None], B, axis=0)
    mass = np.repeat(np.asarray(m.body_mass)[None], B, axis=0)
    inertia = np.repeat(np.asarray(m.body_inertia)[None], B, axis=0)
    invw = np.repeat(np.asarray(m.body_invweight0)[None], B, axis=0)
    mu = np.asarray(cases.mu, dtype=float)
    factor = np.asarray(cases.mass, dtype=float) / np.asarray(scenario.cups.mass, dtype=float)
    for i in range(scenario.n_cups):
        fric[:, scene.cup_geoms[i], 0] = mu[:, i : i + 1]
        b = scene.cup_body[i]
        mass[:, b] = m.body_mass[b] * factor[:, i]
        inertia[:, b] = m.body_inertia[b] * factor[:, i : i + 1]
        invw[:, b] = m.body_invweight0[b] / factor[:, i : i + 1]
    return {"geom_friction": fric, "body_mass": mass, "body_inertia": inertia, "body_invweight0": invw}
