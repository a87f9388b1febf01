"""Clearance replay in C MuJoCo: the robot file compiled by MuJoCo, with the body shapes of
``dynamics/clearance.py`` attached to its links (link capsules, the tray as a box of its usable
surface and ``ContactParams.tray_thickness``, every cup as an upright cylinder of twice its
centre of mass height) and the scenario's obstacles as static world geoms. The joint trajectory
is played on MuJoCo's own kinematics (``mj_kinematics``), and at every sample MuJoCo's collision
detection (``mj_collision``: contacts between a body shape and an obstacle) and its distance
query (``mj_geomDistance``) are read. The robot file's own geoms are left out of the check."""

from __future__ import annotations

import dataclasses

import numpy as np

from ..errors import field_error
from .scene import ContactParams, _tray_box


@dataclasses.dataclass(frozen=True)
class ClearanceReplay:
    """What the MuJoCo clearance replay found over the sampled times."""

    time: np.ndarray
    """[T] sampled times (s)."""
    min_distance: np.ndarray
    """[T] smallest MuJoCo distance between a body shape and an obstacle at each time (m)."""
    contacts: np.ndarray
    """[T] number of MuJoCo contacts between a body shape and an obstacle at each time."""
    body_geoms: tuple
    """Names of the body shapes."""
    obstacle_geoms: tuple
    """Names of the obstacle geoms."""


def clearance_model(scenario, params: ContactParams | None = None):
    """(mujoco.MjModel, body geom ids, obstacle geom ids, qpos address of every joint)."""
    import mujoco

    from ..dynamics.kinematics import _tray_in_last_link
    from ..model.loader import model_spec

    obs, robot = scenario.obstacles, scenario.robot
    if obs is None:
        raise field_error("scenario.obstacles", None, "a scenario with [[obstacles]]")
    params = params or ContactParams()
    spec = model_spec(robot.source)
    for g in spec.geoms:
        g.contype, g.conaffinity = 0, 0
    f = lambda x: np.asarray(x, dtype=float)  # noqa: E731
    n = robot.n_joints
    anchors = f(robot.joint_anchor)
    ends = [f(robot.link_pos[j + 1]) + f(robot.link_rot[j + 1]) @ anchors[j + 1] for j in range(n - 1)] + [f(robot.ee_pos)]
    body_names = []

    def body_geom(body, name, **kw):
        body.add_geom(name=name, contype=1, conaffinity=0, **kw)
        body_names.append(name)

    for j, link in enumerate(robot.link_names):
        body = spec.body(link)
        fromto = np.concatenate([anchors[j], ends[j]])
        if np.linalg.norm(ends[j] - anchors[j]) < 1e-9:
            body_geom(body, f"clear_{link}", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[float(obs.link_radius[j]), 0, 0], pos=anchors[j])
        else:
            body_geom(body, f"clear_{link}", type=mujoco.mjtGeom.mjGEOM_CAPSULE, size=[float(obs.link_radius[j]), 0, 0], fromto=fromto)
    last = spec.body(robot.link_names[-1])
    r_e, p_e = (f(x) for x in _tray_in_last_link(robot))
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, r_e.reshape(-1))
    tray = last.add_body(name="clear_tray_frame", pos=p_e, quat=quat)
    box_c, box_h = _tray_box(f(scenario.tray_extent), params)
    body_geom(tray, "clear_tray", type=mujoco.mjtGeom.mjGEOM_BOX, size=box_h, pos=box_c)
    for i, cname in enumerate(scenario.cup_names):
        h_c, r0 = float(scenario.cups.com_height[i]), float(scenario.cups.footprint_radius[i])
        pos = np.concatenate([f(scenario.cups.position[i]), [h_c]])
        body_geom(tray, f"clear_cup_{cname}", type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[r0, h_c, 0], pos=pos)
    obstacle_names = []
    for i, name in enumerate(obs.cap_names):
        a, b, r = f(obs.cap_a[i]), f(obs.cap_b[i]), float(obs.cap_radius[i])
        kw = (dict(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[r, 0, 0], pos=a) if obs.cap_shapes[i] == "sphere"
              else dict(type=mujoco.mjtGeom.mjGEOM_CAPSULE, size=[r, 0, 0], fromto=np.concatenate([a, b])))
        spec.worldbody.add_geom(name=f"obstacle_{name}", contype=0, conaffinity=1, **kw)
        obstacle_names.append(f"obstacle_{name}")
    for i, name in enumerate(obs.box_names):
        q = np.zeros(4)
        mujoco.mju_mat2Quat(q, f(obs.box_rot[i]).reshape(-1))
        spec.worldbody.add_geom(name=f"obstacle_{name}", type=mujoco.mjtGeom.mjGEOM_BOX, size=f(obs.box_half[i]),
                                pos=f(obs.box_center[i]), quat=q, contype=0, conaffinity=1)
        obstacle_names.append(f"obstacle_{name}")
    model = spec.compile()
    gid = lambda names: np.array([model.geom(nm).id for nm in names])  # noqa: E731
    qadr = np.array([model.jnt_qposadr[model.joint(j).id] for j in robot.joint_names])
    return model, gid(body_names), gid(obstacle_names), qadr, tuple(body_names), tuple(obstacle_names)


def replay_clearance(scenario, q_of_t, times, params: ContactParams | None = None, distmax: float = 1.0) -> ClearanceReplay:
    """Play the joint path ``q_of_t(t)`` [n] at ``times`` [T] (s) in MuJoCo (module doc)."""
    import mujoco

    model, body, obst, qadr, bnames, onames = clearance_model(scenario, params)
    data = mujoco.MjData(model)
    body_set, obst_set = set(body.tolist()), set(obst.tolist())
    dmin, ncon = np.zeros(len(times)), np.zeros(len(times), dtype=int)
    fromto = np.zeros(6)
    for k, t in enumerate(times):
        data.qpos[qadr] = np.asarray(q_of_t(t), dtype=float)
        mujoco.mj_kinematics(model, data)
        mujoco.mj_collision(model, data)
        pairs = {tuple(sorted((int(c.geom1), int(c.geom2)))) for c in data.contact[: data.ncon]}
        ncon[k] = sum(1 for a, b in pairs if (a in body_set and b in obst_set) or (b in body_set and a in obst_set))
        dmin[k] = min(mujoco.mj_geomDistance(model, data, int(b), int(o), distmax, fromto) for b in body for o in obst)
    return ClearanceReplay(np.asarray(times, dtype=float), dmin, ncon, bnames, onames)


def replay_solution_clearance(scenario, sol, samples: int = 400, params: ContactParams | None = None) -> ClearanceReplay:
    """``replay_clearance`` of a ``Solution``'s piecewise-cubic joint path at ``samples`` times."""
    import jax.numpy as jnp

    from .replay import sample, trajectory_from_solution

    traj = trajectory_from_solution(sol)
    times = np.linspace(0.0, float(sol.t_e), samples)
    return replay_clearance(scenario, lambda t: np.asarray(sample(traj, jnp.asarray(t))[0]), times, params)
