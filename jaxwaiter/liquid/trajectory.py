"""The filled cup's motion along a solved trajectory: dense joint samples (exact cubic between
nodes, piecewise-constant jerk), the cup frame's world motion for the SPH (``ContainerMotion``
arrays) and the specific force at the slosh mass for the mechanical model.

The cup frame C of cup k: origin at its footprint centre on the tray (tray frame E point
(x_k, y_k, 0)), axes those of E (the cup stands upright on the tray). After t_e the arm
rests at the goal (the liquid keeps moving).

Shapes: T samples; q, qd, qdd [T, n]; motion arrays as in ``motion``.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ..dynamics.kinematics import tray_motion, tray_point_motion


class JointSamples(NamedTuple):
    """Joint trajectory at times ``t`` [T]: ``q``, ``qd``, ``qdd`` [T, n]."""

    t: Any
    q: Any
    qd: Any
    qdd: Any


def dense_joints(sol, dt: float, t_after: float = 0.0) -> JointSamples:
    """Exact samples every dt on [0, t_e + t_after] of the solution's jerk-piecewise-constant
    trajectory (rest at the goal after t_e)."""
    time = np.asarray(sol.time, float)
    q, qd, qdd, u = (np.asarray(a, float) for a in (sol.q, sol.qd, sol.qdd, sol.u))
    te = float(time[-1])
    t = np.arange(0.0, te + t_after + 1e-12, dt)
    k = np.clip(np.searchsorted(time, t, side="right") - 1, 0, len(time) - 2)
    tau = np.clip(t - time[k], 0.0, None)[:, None]
    inside = (t <= te)[:, None]
    uk = u[k]
    qs = q[k] + qd[k] * tau + qdd[k] * tau**2 / 2 + uk * tau**3 / 6
    qds = qd[k] + qdd[k] * tau + uk * tau**2 / 2
    qdds = qdd[k] + uk * tau
    qs = np.where(inside, qs, q[-1][None, :])
    qds = np.where(inside, qds, 0.0)
    qdds = np.where(inside, qdds, 0.0)
    return JointSamples(t, qs, qds, qdds)


def cup_frame_motion(robot, js: JointSamples, cup_xy) -> dict:
    """World motion of the cup frame C at the samples: dict of numpy arrays rot [T, 3, 3],
    pos, vel, acc [T, 3] (C origin), omega, alpha [T, 3] (C coordinates), t [T], gravity [3]."""
    r_E = jnp.asarray([float(cup_xy[0]), float(cup_xy[1]), 0.0])

    def one(q, qd, qdd):
        fm = tray_motion(robot, q, qd, qdd)
        pm = tray_point_motion(robot, q, qd, qdd, r_E)
        return fm.rot, pm.pos, pm.vel, pm.acc, fm.rot.T @ fm.omega, fm.rot.T @ fm.alpha

    out = jax.jit(jax.vmap(one))(jnp.asarray(js.q), jnp.asarray(js.qd), jnp.asarray(js.qdd))
    names = ("rot", "pos", "vel", "acc", "omega", "alpha")
    d = {k: np.asarray(v) for k, v in zip(names, out)}
    d["t"] = np.asarray(js.t)
    d["gravity"] = np.asarray(robot.gravity)
    return d


def specific_force(robot, q, qd, qdd, r_E):
    """[3] s = R_E^T (a_P - g) at the tray point r_E [3] (the slosh model's drive)."""
    fm = tray_motion(robot, q, qd, qdd)
    pm = tray_point_motion(robot, q, qd, qdd, r_E)
    return fm.rot.T @ (pm.acc - robot.gravity)
