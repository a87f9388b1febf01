"""Replay of a solved trajectory in the verification scene: references, controls, initial states.

Shapes (B cases, n joints, k cups, N intervals, T simulation steps):
  Trajectory: time [N+1], q/qd/qdd [N+1, n], u [N, n] (jerk, constant per interval), t_e []
  Cases:      mu [B, k], mass [B, k], position [B, k, 2], scale [B]
  controls    [B, T, n]    qpos0 [B, nq]

Timeline of one case (simulation time t): the robot holds q0 for ``settle`` s (the cups
settle onto the tray), then plays the trajectory time-scaled by ``scale`` (q_s(t') = q(scale t'),
so scale > 1 is faster), then holds qe; the run lasts settle + max(t_e / scale) + ``tail``,
so every case gets at least ``tail`` (0.5 s) after its own end.

How the robot follows q(t): stiff tracking with feed-forward. Each joint has a PD loop
(kp = omega^2 M_jj, kv = 2 omega M_jj, omega = 100 rad/s, see scene.py) plus the inverse
dynamics torque of jaxwaiter's model (the cups rigidly attached, viscous friction and armature
included; Coulomb friction is absent from the scene). With an exact model the PD loop only
removes integration drift. Why not kinematic replay: ``mujoco.rollout`` applies controls, it
cannot overwrite joint positions per step, and a robot whose qpos is overwritten has no
consistent qvel for the contact velocities; tracking keeps one physical model for both backends.
The reference at step i is the exact polynomial of the triple integrator (piecewise-constant
jerk) at t_i, the start of the step.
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
    f = lambda x: jnp.asarray(np.asarray(x, dtype=float))  # noqa: E731
    return Trajectory(f(sol.time), f(sol.q), f(sol.qd), f(sol.qdd), f(sol.u))


def nominal_cases(scenario, n: int = 1) -> Cases:
    """n copies of the scenario's own case (mu0, masses, positions, scale 1)."""
    c = scenario.cups
    rep = lambda x: np.repeat(np.asarray(x, dtype=float)[None], n, axis=0)  # noqa: E731
    return Cases(rep(c.mu0), rep(c.mass), rep(c.position), np.ones(n))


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
    """Scaled reference (q, qd, qdd) [n] at simulation time t."""
    q, qd, qdd = sample(traj, scale * (t - settle))
    return q, scale * qd, scale * scale * qdd


def control(robot_ff, cups, traj: Trajectory, scale, t, kp, kv, settle: float):
    """Tracking control [n] at simulation time t: feed-forward + kp q_ref + kv qd_ref."""
    from ..dynamics.inverse_dynamics import inverse_dynamics_with_objects

    q, qd, qdd = reference(traj, scale, t, settle)
    tau = inverse_dynamics_with_objects(robot_ff, cups, q, qd, qdd)
    return tau + kp * q + kv * qd


def feedforward_robot(scenario):
    """The robot as simulated: jaxwaiter's model without Coulomb friction (absent from the scene)."""
    r = scenario.robot
    return replace(r, coulomb=jnp.zeros_like(r.coulomb))


def n_steps(traj: Trajectory, cases: Cases, dt: float, settle: float, tail: float) -> int:
    """Steps T of a batched run: settle + the longest scaled trajectory + tail."""
    t_e = float(np.asarray(traj.time)[-1])
    return int(np.ceil((settle + t_e / float(np.min(np.asarray(cases.scale))) + tail) / dt))


@partial(jax.jit, static_argnames=("settle",))
def _controls(robot_ff, cups_b, traj, scale_b, t, kp, kv, settle):
    def one_case(cups, scale):
        return jax.vmap(lambda tt: control(robot_ff, cups, traj, scale, tt, kp, kv, settle))(t)

    return jax.vmap(one_case)(cups_b, scale_b)


def controls(scene, scenario, traj: Trajectory, cases: Cases, t, settle: float):
    """[B, T, n] tracking controls of every case at the step start times t [T] (float64)."""
    jc = jax.tree_util.tree_map(jnp.asarray, cases)
    cups_b = jax.vmap(lambda b: case_cups(scenario, jc, b))(jnp.arange(cases.n_cases))
    out = _controls(
        feedforward_robot(scenario), cups_b, traj, jnp.asarray(cases.scale), jnp.asarray(t),
        jnp.asarray(scene.kp), jnp.asarray(scene.kv), settle,
    )
    return np.asarray(out)


def initial_qpos(scene, scenario, cases: Cases) -> np.ndarray:
    """[B, nq] qpos at t = 0: robot at q0, each cup's footprint on the tray at its position."""
    import mujoco

    from ..dynamics.kinematics import tray_pose

    pose = tray_pose(scenario.robot, scenario.q0)
    r_e, o_e = np.asarray(pose.rot), np.asarray(pose.pos)
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, r_e.flatten())
    qpos = np.repeat(np.asarray(scene.model.qpos0, dtype=float)[None], cases.n_cases, axis=0)
    qpos[:, scene.robot_qpos] = np.asarray(scenario.q0, dtype=float)
    h_c = np.asarray(scenario.cups.com_height, dtype=float)
    pos = np.asarray(cases.position, dtype=float)
    for i, adr in enumerate(scene.cup_qpos):
        com = np.concatenate([pos[:, i], np.full((cases.n_cases, 1), h_c[i])], axis=1)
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
