"""C MuJoCo backend: one model per case, ``mujoco.rollout`` over threads (float64).

Shapes: qpos0 [B, nq], controls [B, T, n] -> qpos [B, T+1, nq], qvel [B, T+1, nv] (row 0 is
the initial state, row i the state after i steps).
"""

from __future__ import annotations

import copy
import os

import numpy as np


def case_models(model, fields: dict[str, np.ndarray]) -> list:
    """One MjModel per case with the per-case arrays of ``replay.case_model_fields``; cases
    with equal arrays share one model."""
    B = next(iter(fields.values())).shape[0]
    models, cache = [], {}
    for b in range(B):
        key = b"".join(np.ascontiguousarray(v[b]).tobytes() for v in fields.values())
        if key not in cache:
            m = copy.copy(model)
            for name, v in fields.items():
                getattr(m, name)[...] = v[b]
            cache[key] = m
        models.append(cache[key])
    return models


def rollout(model, fields, qpos0, controls, nthread: int | None = None):
    """Run every case; returns (qpos [B, T+1, nq], qvel [B, T+1, nv])."""
    import mujoco
    from mujoco import rollout as mj_rollout

    models = case_models(model, fields)
    B, T = controls.shape[:2]
    nthread = nthread or min(os.cpu_count() or 1, B)
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    d = mujoco.MjData(model)
    nstate = mujoco.mj_stateSize(model, spec)
    state0 = np.zeros((B, nstate))
    for b in range(B):
        mujoco.mj_resetData(model, d)
        d.qpos[:] = qpos0[b]
        mujoco.mj_getState(model, d, state0[b], spec)
    datas = [mujoco.MjData(model) for _ in range(nthread)]
    with mj_rollout.Rollout(nthread=nthread) as r:
        state, _ = r.rollout(models, datas, state0, np.ascontiguousarray(controls, dtype=float))
    nq, nv = model.nq, model.nv
    qpos = np.concatenate([qpos0[:, None], state[:, :, 1 : 1 + nq]], axis=1)
    qvel = np.concatenate([np.zeros((B, 1, nv)), state[:, :, 1 + nq : 1 + nq + nv]], axis=1)
    return qpos, qvel


def contact_wrench(model, fields, scene, qpos, qvel, ctrl, b: int):
    """[S, k, 6] force and moment the tray exerts on each cup, summed over its contacts
    (mj_contactForce), about the footprint centre P, WORLD axes, at S given states of case b
    (qpos [S, nq], qvel [S, nv], ctrl [S, n]). Also returns P [S, k, 3] in the world."""
    import mujoco

    m = case_models(model, {k: v[b : b + 1] for k, v in fields.items()})[0]
    d = mujoco.MjData(m)
    S, k = qpos.shape[0], len(scene.cup_body)
    out = np.zeros((S, k, 6))
    p_world = np.zeros((S, k, 3))
    geom_cup = {int(g): i for i, gs in enumerate(scene.cup_geoms) for g in gs}
    f6 = np.zeros(6)
    for s in range(S):
        d.qpos[:], d.qvel[:], d.ctrl[:] = qpos[s], qvel[s], ctrl[s]
        mujoco.mj_forward(m, d)
        for i, b_id in enumerate(scene.cup_body):
            rot = d.xmat[b_id].reshape(3, 3)
            p_world[s, i] = d.xpos[b_id] - rot @ np.array([0.0, 0.0, _com_h(scene, m, i)])
        for c in range(d.ncon):
            con = d.contact[c]
            g1, g2 = int(con.geom1), int(con.geom2)
            if g1 in geom_cup and g2 == scene.tray_geom:
                i, sign = geom_cup[g1], -1.0
            elif g2 in geom_cup and g1 == scene.tray_geom:
                i, sign = geom_cup[g2], 1.0
            else:
                continue
            mujoco.mj_contactForce(m, d, c, f6)
            frame = np.asarray(con.frame).reshape(3, 3)  # rows: normal (geom1 -> geom2), tangents
            f = sign * frame.T @ f6[:3]  # force on the cup, world axes
            tq = sign * frame.T @ f6[3:]
            out[s, i, :3] += f
            out[s, i, 3:] += np.cross(con.pos - p_world[s, i], f) + tq
    return out, p_world


def _com_h(scene, model, i: int) -> float:
    """Height of cup i's centre of mass above its footprint (from the sphere offsets)."""
    g = scene.cup_geoms[i][0]
    return float(model.geom_size[g][0] - model.geom_pos[g][2])
