"""Render the frames of a prepared job with MuJoCo's offscreen renderer (run as a separate
process so that the OpenGL platform, MUJOCO_GL, is chosen for it alone and a failing driver
cannot take the caller down).

    python _mujoco_worker.py JOB.npz FRAMES.npy

JOB.npz holds the model file name, qpos [F, nq], the joint chain [F, P, 3], the cameras
[F, C, 6] (C views side by side), the cup bodies with their cylinder sizes and colours, the
floor, the static obstacles [o, 20] (type, size, position, orientation, colour), the link radii, the scene's extent and the frame size; FRAMES.npy receives uint8
[F, H, W, 3]. Only numpy and mujoco are imported.
"""

import sys

import numpy as np


def _add(mujoco, scn, kind, size, pos, mat, rgba):
    if scn.ngeom >= scn.maxgeom:
        return None
    g = scn.geoms[scn.ngeom]
    mujoco.mjv_initGeom(g, kind, np.asarray(size, float), np.asarray(pos, float), np.asarray(mat, float).ravel(), np.asarray(rgba, np.float32))
    scn.ngeom += 1
    return g


_BACKGROUND = (242, 243, 246)
"""Colour of the empty background."""
_DIVIDER = (170, 172, 178)
"""Colour of the line between two views."""
_LINK_RGBA, _JOINT_RGBA, _FLOOR_RGBA = (0.35, 0.37, 0.42, 1.0), (0.95, 0.55, 0.15, 1.0), (0.82, 0.84, 0.86, 1.0)
"""Colours of the links, the joints and the floor."""


def _add_sun(mujoco, scn) -> None:
    """A directional light from above (the verification scene has only the headlight)."""
    if scn.nlight >= len(scn.lights):
        return
    light = scn.lights[scn.nlight]
    light.type = mujoco.mjtLightType.mjLIGHT_DIRECTIONAL
    light.headlight = 0
    light.dir[:] = np.array([0.3, -0.4, -1.0]) / np.linalg.norm([0.3, -0.4, -1.0])
    light.pos[:] = (0.0, 0.0, 10.0)
    light.diffuse[:] = 0.5
    light.ambient[:] = 0.0
    light.specular[:] = 0.2
    light.castshadow = 0
    scn.nlight += 1


def main(job_path: str, frames_path: str) -> int:
    import mujoco

    with np.load(job_path) as npz:
        job = {key: npz[key] for key in npz.files}
    model = mujoco.MjModel.from_binary_path(str(job["model_path"]))
    height, width = (int(v) for v in job["size"])
    model.vis.global_.offwidth = max(int(model.vis.global_.offwidth), width)
    model.vis.global_.offheight = max(int(model.vis.global_.offheight), height)
    model.vis.headlight.ambient[:] = 0.4
    model.vis.headlight.diffuse[:] = 0.35
    model.stat.extent = float(job["extent"])  # near and far clipping planes scale with it
    far_plane = float(model.vis.map.zfar) * float(model.stat.extent)
    cameras = job["camera"]  # [F, C, 6]: lookat, distance, azimuth, elevation; C views side by side
    n_frames, n_views = cameras.shape[:2]
    widths = [width // n_views + (1 if c < width % n_views else 0) for c in range(n_views)]
    colour = [mujoco.Renderer(model, height, w) for w in widths]
    depth = [mujoco.Renderer(model, height, w) for w in widths]
    for r in depth:
        r.enable_depth_rendering()
    data = mujoco.MjData(model)
    cam = mujoco.MjvCamera()
    out = np.lib.format.open_memmap(frames_path, mode="w+", dtype=np.uint8, shape=(n_frames, height, width, 3))
    for f in range(n_frames):
        data.qpos[:] = job["qpos"][f]
        mujoco.mj_kinematics(model, data)
        views = []
        for c in range(n_views):
            cam.lookat[:] = cameras[f, c, :3]
            cam.distance, cam.azimuth, cam.elevation = (float(v) for v in cameras[f, c, 3:])
            rgb = _draw(mujoco, colour[c], data, cam, job, f)
            z = _draw(mujoco, depth[c], data, cam, job, f)
            rgb[z >= 0.99 * far_plane] = _BACKGROUND  # nothing drawn there
            views.append(rgb)
        frame = np.concatenate(views, axis=1)
        for x in np.cumsum(widths)[:-1]:
            frame[:, x - 1 : x + 1] = _DIVIDER
        out[f] = frame
    out.flush()
    for r in colour + depth:
        r.close()
    return 0


def _draw(mujoco, renderer, data, cam, job, f):
    """The renderer's image (RGB, or depth where enabled) of frame f: the model's geoms, the
    floor, the obstacles, the arm (capsules between the chain points, spheres at the joints) and the cups."""
    eye = np.eye(3)
    renderer.update_scene(data, camera=cam)
    scn = renderer.scene
    _add_sun(mujoco, scn)
    _add(mujoco, scn, mujoco.mjtGeom.mjGEOM_BOX, job["floor"][3:], job["floor"][:3], eye, _FLOOR_RGBA)
    for o in job.get("obstacles", np.zeros((0, 20))):
        _add(mujoco, scn, int(o[0]), o[1:4], o[4:7], o[7:16], o[16:20])
    link_radius, joint_radius = (float(v) for v in job["radii"])
    pts = job["chain"][f]
    for a, b in zip(pts[:-1], pts[1:]):
        if np.linalg.norm(b - a) > 1e-6:
            g = _add(mujoco, scn, mujoco.mjtGeom.mjGEOM_CAPSULE, np.zeros(3), np.zeros(3), eye, _LINK_RGBA)
            if g is not None:
                mujoco.mjv_connector(g, mujoco.mjtGeom.mjGEOM_CAPSULE, link_radius, a, b)
    for p in pts[1:-2]:
        _add(mujoco, scn, mujoco.mjtGeom.mjGEOM_SPHERE, (joint_radius, 0, 0), p, eye, _JOINT_RGBA)
    for i, b in enumerate(job["cup_body"]):
        _add(mujoco, scn, mujoco.mjtGeom.mjGEOM_CYLINDER, job["cup_size"][i], data.xpos[b], data.xmat[b], job["cup_rgba"][i])
    return renderer.render()


if __name__ == "__main__":
    sys.exit(main(sys.argv[1], sys.argv[2]))
