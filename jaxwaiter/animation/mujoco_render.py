"""The MuJoCo renderer: the verification scene (jaxwaiter.verification.scene: tray patches
and free cups) drawn by MuJoCo's offscreen renderer, with the arm's links as capsules between
its joint centres, the cups as cylinders, the scenario's obstacles (spheres, capsules, boxes)
and a floor added to each frame. With cups, each
frame is two views side by side: the whole arm, and a close-up that follows the tray.

Rendering runs in a child process (``_mujoco_worker.py``) per OpenGL platform tried: the
``MUJOCO_GL`` of the environment if set, then EGL (GPU or headless drivers), then OSMesa
(software). ``RendererUnavailable`` says why none opened.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
from typing import Iterator

import numpy as np

from ..errors import JaxwaiterError
from .motion import Motion, scene_points
from .style import CUP_RGBA, OBSTACLE_RGBA

GL_PLATFORMS = ("egl", "osmesa")
"""OpenGL platforms tried, in order, after the environment's MUJOCO_GL."""

_TRAY_RGBA = (0.72, 0.74, 0.78, 1.0)
"""Colour of the tray."""


class RendererUnavailable(JaxwaiterError):
    """No OpenGL context for MuJoCo's offscreen renderer could be opened."""


def _scene_model(scenario):
    """(MjModel, cup qpos addresses, patch qpos addresses, cup body ids) of the drawn scene."""
    import mujoco

    if not scenario.n_cups:
        return mujoco.MjModel.from_xml_string("<mujoco><worldbody/></mujoco>"), [], [], np.zeros(0, dtype=int)
    from ..verification.scene import build_scene

    scene = build_scene(scenario)
    m = scene.model
    m.geom_rgba[scene.patch_geom] = _TRAY_RGBA
    m.geom_rgba[scene.cup_geoms.ravel(), 3] = 0.0  # the footprint spheres; the cups are drawn as cylinders
    return m, scene.cup_qpos, scene.patch_qpos, scene.cup_body


def _qpos(model, m: Motion, scenario, cup_qpos, patch_qpos) -> np.ndarray:
    """[F, nq]: each tray patch on the tray (origin at its cup's rest centre of mass), each cup
    at its pose of ``m``."""
    import mujoco

    F = len(m.time)
    qpos = np.repeat(np.asarray(model.qpos0, dtype=float)[None], F, axis=0)
    if not len(cup_qpos):
        return qpos
    rest = np.concatenate([np.asarray(scenario.cups.position, dtype=float), m.cup_com_height[:, None]], axis=1)
    patch = m.tray_pos[:, None, :] + np.einsum("fij,kj->fki", m.tray_rot, rest)
    quat = np.zeros(4)
    for f in range(F):
        for i, (ca, pa) in enumerate(zip(cup_qpos, patch_qpos)):
            qpos[f, pa : pa + 3] = patch[f, i]
            mujoco.mju_mat2Quat(quat, m.tray_rot[f].ravel())
            qpos[f, pa + 3 : pa + 7] = quat
            qpos[f, ca : ca + 3] = m.cup_com[f, i]
            mujoco.mju_mat2Quat(quat, m.cup_rot[f, i].ravel())
            qpos[f, ca + 3 : ca + 7] = quat
    return qpos


def _view(m: Motion, close_up: bool) -> tuple[np.ndarray, np.ndarray, float]:
    """(cameras [F, C, 6] of lookat, distance, azimuth, elevation; floor [pos 3, half size 3];
    the scene's size in m). View 0 shows the whole arm; with ``close_up`` view 1 follows the
    tray from closer."""
    pts = scene_points(m)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    lo[2] = min(lo[2], 0.0)
    scale = float(np.max(hi - lo))
    F = len(m.time)
    whole = np.tile(np.concatenate([(lo + hi) / 2, [1.5 * scale + 0.3, 135.0, -20.0]]), (F, 1))
    views = [whole]
    if close_up:
        size = float(np.max(np.ptp(m.tray_corners, axis=0)))
        centre = m.tray_pos + np.einsum("fij,j->fi", m.tray_rot, m.tray_corners.mean(axis=0))
        views.append(np.concatenate([centre, np.tile([3.0 * size + 0.1, 135.0, -35.0], (F, 1))], axis=1))
    half = max(float(np.max(np.abs(pts[:, :2]))), 0.3) * 1.4
    floor = np.array([0.0, 0.0, -0.005, half, half, 0.005])
    return np.stack(views, axis=1), floor, scale


def obstacle_job(m: Motion) -> np.ndarray:
    """[o, 20] the worker's rows of the obstacles: mjtGeom type, size [3], position [3],
    orientation [9] (row-major), colour [4]."""
    import mujoco

    kind = {"sphere": mujoco.mjtGeom.mjGEOM_SPHERE, "capsule": mujoco.mjtGeom.mjGEOM_CAPSULE, "box": mujoco.mjtGeom.mjGEOM_BOX}
    rows = [np.concatenate([[int(kind[o.kind])], o.size, o.pos, np.asarray(o.rot).ravel(), OBSTACLE_RGBA]) for o in m.obstacles]
    return np.array(rows, dtype=float).reshape(len(rows), 20)


def frames(m: Motion, scenario, width: int, height: int) -> Iterator[np.ndarray]:
    """Yield the frames [height, width, 3] (uint8) of ``m`` rendered by MuJoCo; raises
    ``RendererUnavailable`` (before the first frame) where no OpenGL platform opens."""
    import mujoco

    model, cup_qpos, patch_qpos, cup_body = _scene_model(scenario)
    k = len(cup_body)
    camera, floor, scale = _view(m, close_up=k > 0)
    with tempfile.TemporaryDirectory(prefix="jaxwaiter-render-") as tmp:
        model_path = os.path.join(tmp, "scene.mjb")
        mujoco.mj_saveModel(model, model_path, None)
        job = os.path.join(tmp, "job.npz")
        np.savez(
            job, model_path=np.array(model_path), size=np.array([height, width]), qpos=_qpos(model, m, scenario, cup_qpos, patch_qpos),
            chain=m.chain, cup_body=np.asarray(cup_body, dtype=int),
            cup_size=np.stack([m.cup_radius, m.cup_com_height, np.zeros(k)], axis=1) if k else np.zeros((0, 3)),
            cup_rgba=np.array([CUP_RGBA[i % len(CUP_RGBA)] for i in range(k)]).reshape(k, 4),
            floor=floor, obstacles=obstacle_job(m), camera=camera, radii=np.array([0.016 * scale, 0.022 * scale]), extent=np.array(scale),
        )
        out = os.path.join(tmp, "frames.npy")
        _run_worker(job, out)
        for frame in np.load(out, mmap_mode="r"):
            yield np.array(frame)


def _run_worker(job: str, out: str) -> str:
    """Run the worker under each OpenGL platform until one succeeds; returns its name."""
    worker = os.path.join(os.path.dirname(os.path.abspath(__file__)), "_mujoco_worker.py")
    env_gl = os.environ.get("MUJOCO_GL", "").strip().lower()
    tried = []
    for gl in dict.fromkeys([p for p in (env_gl, *GL_PLATFORMS) if p]):
        env = {**os.environ, "MUJOCO_GL": gl, "PYOPENGL_PLATFORM": gl}
        proc = subprocess.run([sys.executable, worker, job, out], env=env, capture_output=True, text=True)
        if proc.returncode == 0:
            return gl
        lines = [ln for ln in proc.stderr.strip().splitlines() if ln.strip()]
        tried.append(f"{gl}: {lines[-1] if lines else f'exit status {proc.returncode}'}")
    raise RendererUnavailable(
        "backend = 'mujoco' is unavailable: no OpenGL context opened for MuJoCo's offscreen renderer ("
        + "; ".join(tried) + "); use --backend matplotlib"
    )
