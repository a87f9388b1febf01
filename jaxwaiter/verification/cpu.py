"""C MuJoCo backend: one model per case, ``mujoco.rollout`` over threads (float64).

Shapes: qpos0 [B, nq], controls [B, T, nbody * 6] (xfrc_applied per step) -> qpos [B, T+1, nq],
qvel [B, T+1, nv] (row 0 is the initial state, row i the state after i steps).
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
    B, _T = controls.shape[:2]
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
        state, _ = r.rollout(
            models, datas, state0, np.ascontiguousarray(controls, dtype=float),
            control_spec=int(mujoco.mjtState.mjSTATE_XFRC_APPLIED),
        )
    nq, nv = model.nq, model.nv
    qpos = np.concatenate([qpos0[:, None], state[:, :, 1 : 1 + nq]], axis=1)
    qvel = np.concatenate([np.zeros((B, 1, nv)), state[:, :, 1 + nq : 1 + nq + nv]], axis=1)
    return qpos, qvel


def contact_wrench(model, fields, scene, qpos, qvel, xfrc, b: int):
    """[S, k, 6] force and moment each tray patch exerts on its cup, summed over the contacts
    (mj_contactForce), about the cup's footprint centre P, in the PATCH frame (= tray frame E
    axes), at S states of case b (qpos [S, nq], qvel [S, nv], xfrc [S, nbody * 6])."""
    import mujoco

    m = copy.copy(case_models(model, {key: v[b : b + 1] for key, v in fields.items()})[0])
    # the soft-constraint problem of a state is convex with a unique solution: solve it to the
    # end (no early stop), so the forces do not depend on the warm start the rollout had
    m.opt.tolerance, m.opt.iterations, m.opt.ls_iterations = 0.0, 200, 50
    d = mujoco.MjData(m)
    S, k = qpos.shape[0], len(scene.cup_body)
    out = np.zeros((S, k, 6))
    geom_cup = {int(g): i for i, gs in enumerate(scene.cup_geoms) for g in gs}
    patch_cup = {int(g): i for i, g in enumerate(scene.patch_geom)}
    h_c = np.array([float(m.geom_size[g[-1]][0] - m.geom_pos[g[-1]][2]) for g in scene.cup_geoms])  # load-ring sphere
    f6 = np.zeros(6)
    for s in range(S):
        d.qpos[:], d.qvel[:] = qpos[s], qvel[s]
        d.xfrc_applied[:] = xfrc[s].reshape(-1, 6)
        mujoco.mj_forward(m, d)
        p = np.array([d.xpos[cb] - d.xmat[cb].reshape(3, 3)[:, 2] * h_c[i] for i, cb in enumerate(scene.cup_body)])
        acc = np.zeros((k, 6))
        for c in range(d.ncon):
            con = d.contact[c]
            g1, g2 = int(con.geom1), int(con.geom2)
            if g1 in geom_cup and patch_cup.get(g2) == geom_cup[g1]:
                i, sign = geom_cup[g1], -1.0
            elif g2 in geom_cup and patch_cup.get(g1) == geom_cup[g2]:
                i, sign = geom_cup[g2], 1.0
            else:
                continue
            mujoco.mj_contactForce(m, d, c, f6)
            frame = np.asarray(con.frame).reshape(3, 3)  # rows: normal (geom1 -> geom2), tangents
            f = sign * frame.T @ f6[:3]  # force on the cup, world axes
            acc[i, :3] += f
            acc[i, 3:] += np.cross(con.pos - p[i], f) + sign * frame.T @ f6[3:]
        for i, pb in enumerate(scene.patch_body):
            rot = d.xmat[pb].reshape(3, 3)
            out[s, i, :3], out[s, i, 3:] = rot.T @ acc[i, :3], rot.T @ acc[i, 3:]
    return out
