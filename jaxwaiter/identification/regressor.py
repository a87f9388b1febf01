"""Regressor form of the inverse dynamics: tau = Theta(q, qd, qdd) p (paper eq. 1).

Notation: n joints, P = 13 n standard parameters, S samples.

Standard parameter vector ``p`` [P], ordered joint by joint (link j is the body joint j moves,
its frame is the robot's link frame, see ``model/robot.py``); block j holds, in this order:

    m        mass of link j (kg)
    mx my mz first moment m * c of link j, link-j axes, about the link-j origin (kg m)
    ixx ixy ixz iyy iyz izz
             rotational inertia of link j about the link-j ORIGIN, link-j axes (kg m^2)
    fv       viscous friction of joint j (N m s/rad)
    fc       Coulomb friction of joint j (N m), torque fc * tanh(qd / coulomb_eps)
    ia       armature (rotor inertia at the joint) (kg m^2)

``parameter_names(robot)`` gives names such as ``'mx_link_2'`` and ``'fv_joint_2'``.
Every term of the inverse dynamics is linear in p (the smooth Coulomb term too: tanh(qd / eps)
is fixed by the state), so Theta is the Jacobian of tau(p), obtained by autodiff of
the same Newton-Euler passes ``inverse_dynamics`` uses (``link_motion``, ``backward_pass``), with spatial inertias built linearly
from p. Theta does not depend on the robot's own inertial numbers, only on its kinematics
and ``coulomb_eps``.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from ..dynamics.inverse_dynamics import backward_pass
from ..dynamics.kinematics import link_motion
from ..dynamics.spatial import skew
from ..model.robot import Robot

LINK_PARAMS = ("m", "mx", "my", "mz", "ixx", "ixy", "ixz", "iyy", "iyz", "izz")
"""Inertial parameters of one link, in their order within its block."""
JOINT_PARAMS = ("fv", "fc", "ia")
"""Friction and armature parameters of one joint, after the link's inertial ones."""
N_PER_JOINT = len(LINK_PARAMS) + len(JOINT_PARAMS)
"""Standard parameters per joint (13)."""


def parameter_names(robot: Robot) -> list[str]:
    """Names of the P = 13 n standard parameters, in the order of ``p``."""
    names = []
    for link, joint in zip(robot.link_names, robot.joint_names):
        names += [f"{k}_{link}" for k in LINK_PARAMS] + [f"{k}_{joint}" for k in JOINT_PARAMS]
    return names


def standard_parameters(robot: Robot):
    """The robot's standard parameter vector p [P] (inertia moved to the link origin)."""
    m = robot.mass
    c = robot.com
    h = m[:, None] * c
    cc = jnp.einsum("ni,ni->n", c, c)
    i_o = robot.inertia + m[:, None, None] * (cc[:, None, None] * jnp.eye(3)[None] - jnp.einsum("ni,nj->nij", c, c))
    six = jnp.stack(
        [i_o[:, 0, 0], i_o[:, 0, 1], i_o[:, 0, 2], i_o[:, 1, 1], i_o[:, 1, 2], i_o[:, 2, 2]], axis=1
    )
    blocks = jnp.concatenate(
        [m[:, None], h, six, robot.damping[:, None], robot.coulomb[:, None], robot.armature[:, None]], axis=1
    )
    return blocks.reshape(-1)


def _unpack(p, n: int):
    """p [P] -> mass [n], first moment [n, 3], inertia about origin [n, 3, 3], fv, fc, ia [n]."""
    b = p.reshape(n, N_PER_JOINT)
    xx, xy, xz, yy, yz, zz = (b[:, 4 + k] for k in range(6))
    i_o = jnp.stack(
        [jnp.stack([xx, xy, xz], -1), jnp.stack([xy, yy, yz], -1), jnp.stack([xz, yz, zz], -1)], axis=1
    )
    return b[:, 0], b[:, 1:4], i_o, b[:, 10], b[:, 11], b[:, 12]


def inertial_to_physical(p, n: int):
    """p [P] -> (mass [n], com [n, 3], inertia about the COM [n, 3, 3]) in link axes (needs m > 0)."""
    m, h, i_o, _, _, _ = _unpack(jnp.asarray(p), n)
    c = h / m[:, None]
    cc = jnp.einsum("ni,ni->n", c, c)
    i_c = i_o - m[:, None, None] * (cc[:, None, None] * jnp.eye(3)[None] - jnp.einsum("ni,nj->nij", c, c))
    return m, c, i_c


def _world_spatial_inertia(m, h_l, i_l, rot, pos):
    """[6, 6] spatial inertia about the world origin, linear in (m, h_l, i_l) given in the link
    frame (pose rot, pos): h = m pos + rot h_l, I_O = rot i_l rot^T - (h^ pos^ + pos^ h^) + m pos^ pos^."""
    h = m * pos + rot @ h_l
    hx, px = skew(h), skew(pos)
    i_w = rot @ i_l @ rot.T - (hx @ px + px @ hx) + m * (px @ px)
    top = jnp.concatenate([i_w, hx], axis=1)
    bot = jnp.concatenate([-hx, m * jnp.eye(3)], axis=1)
    return jnp.concatenate([top, bot], axis=0)


def torques_linear(robot: Robot, p, q, qd, qdd):
    """Joint torques [n] of the standard parameters p [P] at one state; linear in p (the
    robot's own inertial, friction and armature numbers are not used)."""
    n = robot.n_joints
    m, h, i_o, fv, fc, ia = _unpack(p, n)
    g6 = jnp.concatenate([jnp.zeros(3), -robot.gravity])
    lm = link_motion(robot, q, qd, qdd, base_acc=g6)
    inert = jnp.stack([_world_spatial_inertia(m[i], h[i], i_o[i], lm.poses.rot[i], lm.poses.pos[i]) for i in range(n)])
    tau = backward_pass(robot, lm, inert)
    return tau + ia * qdd + fv * qd + fc * jnp.tanh(qd / robot.coulomb_eps)


def regressor(robot: Robot, q, qd, qdd):
    """Theta(q, qd, qdd) [n, P] with tau = Theta p: the Jacobian of ``torques_linear`` in p by
    reverse-mode autodiff (n cotangents instead of P tangents: ~30x cheaper to differentiate
    again, as the excitation optimisation does). Exact at any p since tau is linear in p."""
    p0 = jnp.zeros(N_PER_JOINT * robot.n_joints, dtype=jnp.result_type(q, float))
    return jax.jacrev(lambda p: torques_linear(robot, p, q, qd, qdd))(p0)


CHUNK = 64
"""States per compiled call: longer inputs run in chunks (the last one padded), so every length
reuses one compilation per robot structure."""


@jax.jit
def _stacked(robot: Robot, q, qd, qdd):
    return jax.vmap(regressor, in_axes=(None, 0, 0, 0))(robot, q, qd, qdd)


def map_states(fn, robot: Robot, *arrays, chunk: int = CHUNK) -> np.ndarray:
    """Apply a jitted ``fn(robot, *[chunk, n] arrays)`` to [S, n] arrays in chunks of ``chunk``
    states (the last padded by repeating the final state); returns the [S, ...] results."""
    arrays = [np.asarray(a, float) for a in arrays]
    S = arrays[0].shape[0]
    out = []
    for k in range(0, S, chunk):
        block = [a[k : k + chunk] for a in arrays]
        m = block[0].shape[0]
        if m < chunk:
            block = [np.concatenate([b, np.repeat(b[-1:], chunk - m, axis=0)]) for b in block]
        out.append(np.asarray(fn(robot, *(jnp.asarray(b) for b in block)))[:m])
    return np.concatenate(out) if out else np.zeros((0,))


def stacked_regressor(robot: Robot, q, qd, qdd) -> np.ndarray:
    """Theta at S states, q, qd, qdd [S, n] -> [S, n, P] (numpy; compiled once per robot structure)."""
    return map_states(_stacked, robot, q, qd, qdd)


def random_states(robot: Robot, n_states: int, seed: int = 0, speed: float = 2.0, accel: float = 6.0):
    """n_states random (q, qd, qdd) [S, n] with q inside the position limits (or +-pi), speeds
    and accelerations uniform within the limits (or +-speed, +-accel)."""
    rng = np.random.default_rng(seed)
    lim = robot.limits()
    lo = np.where(np.isfinite(lim["q_min"]), lim["q_min"], -np.pi)
    hi = np.where(np.isfinite(lim["q_max"]), lim["q_max"], np.pi)
    vmax = np.minimum(np.where(np.isfinite(lim["qd_max"]), lim["qd_max"], speed), speed)
    amax = np.minimum(np.where(np.isfinite(lim["qdd_max"]), lim["qdd_max"], accel), accel)
    n = robot.n_joints
    q = rng.uniform(lo, hi, (n_states, n))
    qd = rng.uniform(-1.0, 1.0, (n_states, n)) * vmax
    qdd = rng.uniform(-1.0, 1.0, (n_states, n)) * amax
    return q, qd, qdd
