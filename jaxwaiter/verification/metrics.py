"""Per-cup metrics of simulated runs, relative to the tray, and the model-vs-MuJoCo wrench.

Shapes: qpos [B, S, nq] at S recorded samples; outputs per case and cup [B, k], time series
[B, S, k]. The reference of every relative quantity is sample ``ref`` (the end of the settle
phase, the start of the trajectory), so the cups' sinking into the soft contact is not counted.

- slip: distance the footprint centre P moved on the tray (tray frame E, x-y), m;
- tilt: angle between the cup axis and the tray normal, rad;
- lift: height of the lowest footprint point above its rest height, (z_P - r0 sin tilt), m;
- twist: rotation of the cup about the tray normal relative to the tray, rad;
- fallen: at the end, tilted past the static tipping angle atan(r0 / h_c), or off the tray.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from .._config import G_REF


def quat_to_matrix(quat: np.ndarray) -> np.ndarray:
    """[..., 3, 3] rotation matrices of unit quaternions [..., 4] (w, x, y, z)."""
    q = quat / np.linalg.norm(quat, axis=-1, keepdims=True)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
            np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
            np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
        ],
        -2,
    )


def cup_motion(scene, scenario, qpos: np.ndarray, ref: int) -> dict[str, np.ndarray]:
    """Time series [B, S, k] of slip, tilt, lift, twist and p_rel [B, S, k, 3] (footprint centre
    in the tray frame E, relative to the patch origin; see the module doc)."""
    h_c = np.asarray(scenario.cups.com_height, dtype=float)
    r0 = np.asarray(scenario.cups.footprint_radius, dtype=float)
    com = np.stack([qpos[..., a : a + 3] for a in scene.cup_qpos], axis=-2)  # [B, S, k, 3]
    r_c = quat_to_matrix(np.stack([qpos[..., a + 3 : a + 7] for a in scene.cup_qpos], axis=-2))
    o_t = np.stack([qpos[..., a : a + 3] for a in scene.patch_qpos], axis=-2)
    r_t = quat_to_matrix(np.stack([qpos[..., a + 3 : a + 7] for a in scene.patch_qpos], axis=-2))
    p = com - r_c[..., :, 2] * h_c[:, None]
    p_rel = np.einsum("bskji,bskj->bski", r_t, p - o_t)
    r_rel = np.einsum("bskji,bskjl->bskil", r_t, r_c)
    tilt = np.arccos(np.clip(r_rel[..., 2, 2], -1.0, 1.0))
    yaw = np.arctan2(r_rel[..., 1, 0], r_rel[..., 0, 0])
    twist = np.angle(np.exp(1j * (yaw - yaw[:, ref : ref + 1])))
    slip = np.linalg.norm(p_rel[..., :2] - p_rel[:, ref : ref + 1, :, :2], axis=-1)
    lift = p_rel[..., 2] - r0 * np.sin(tilt) - p_rel[:, ref : ref + 1, :, 2]
    return {"slip": slip, "tilt": tilt, "lift": lift, "twist": twist, "p_rel": p_rel}


def summarize(scenario, motion: dict[str, np.ndarray], ref: int, position: np.ndarray) -> dict[str, np.ndarray]:
    """Per case and cup [B, k]: max slip (mm), max tilt (deg), max lift (mm), max |twist| (deg),
    fallen (bool), from the time series after sample ``ref``; ``position`` [B, k, 2] are the
    cups' rest positions on the tray (frame E)."""
    h_c = np.asarray(scenario.cups.com_height, dtype=float)
    r0 = np.asarray(scenario.cups.footprint_radius, dtype=float)
    ext = np.asarray(scenario.tray_extent, dtype=float)
    after = slice(ref, None)
    final = motion["p_rel"][:, -1, :, :2] + np.asarray(position, dtype=float)
    off_tray = (final[..., 0] < ext[0]) | (final[..., 0] > ext[1]) | (final[..., 1] < ext[2]) | (final[..., 1] > ext[3])
    fallen = (motion["tilt"][:, -1] > np.arctan2(r0, h_c)) | off_tray | (motion["lift"][:, -1] < -r0)
    return {
        "slip_mm": 1e3 * np.max(motion["slip"][:, after], axis=1),
        "tilt_deg": np.degrees(np.max(motion["tilt"][:, after], axis=1)),
        "lift_mm": 1e3 * np.max(motion["lift"][:, after], axis=1),
        "twist_deg": np.degrees(np.max(np.abs(motion["twist"][:, after]), axis=1)),
        "fallen": fallen,
    }


@jax.jit
def _model_wrench(robot, cups, q, qd, qdd):
    from ..dynamics.contact import contact_wrenches_tray

    return jax.vmap(lambda a, b, c: contact_wrenches_tray(robot, cups, a, b, c))(q, qd, qdd)


def model_wrench(robot, cups, q, qd, qdd) -> np.ndarray:
    """[S, k, 6] jaxwaiter's model wrench (tray on cup, at P, frame E) along references [S, n]."""
    return np.asarray(_model_wrench(robot, cups, jnp.asarray(q), jnp.asarray(qd), jnp.asarray(qdd)))


def wrench_errors(sim_tray: np.ndarray, model: np.ndarray, mass: np.ndarray, r0: np.ndarray):
    """RMS over samples of the force error |f_sim - f_model| / (m g) and of the moment error
    |M_sim - M_model| / (m g r0), each [k], from wrenches [S, k, 6] in frame E."""
    ef = np.linalg.norm(sim_tray[..., :3] - model[..., :3], axis=-1) / (mass * G_REF)
    em = np.linalg.norm(sim_tray[..., 3:] - model[..., 3:], axis=-1) / (mass * G_REF * r0)
    return np.sqrt(np.mean(ef**2, axis=0)), np.sqrt(np.mean(em**2, axis=0))
