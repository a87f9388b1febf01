"""The MuJoCo scene of a scenario: the robot, a collision box for the tray, free cups.

Contact representation (the same in C MuJoCo and MJX 3.17, which has no cylinder-box pair):
each cup's footprint is a set of ``2 * n_ring`` small spheres (radius ``sphere_radius``) whose
lowest points lie in the footprint plane, on two aligned rings:

- ``n_ring`` spheres on the rim, radius r0: the support polygon is the regular n_ring-gon
  inscribed in the footprint circle, so the cup tips about the rim at r0 (exactly r0 towards a
  vertex, at least r0 cos(pi / n_ring) between two vertices: 0.924 r0 for n_ring = 8);
- ``n_ring`` spheres on an inner ring of radius r0 / 3.

Every sphere has sliding friction mu (condim 3, elliptic cone), the tray box has friction 0
(MuJoCo takes the larger coefficient of the two geoms, so each cup's mu rules). All spheres
of a cup get the same contact regulariser (it depends on the body's inverse weight, not on the
contact point), so at rest they carry equal normal loads: a uniform spring bed. Hence

- sliding starts at |f_t| = mu f_z (sum of the sphere cones under a common slip direction);
- twisting about the footprint centre starts at |M_z| = mu f_z * mean(radius) =
  mu f_z (r0 + r0 / 3) / 2 = (2/3) mu r0 f_z, the torsional limit of a uniformly loaded disc
  (problem.md section 4). The two-ring layout is the calibration; it needs no condim-4
  torsional friction, which would add to the friction of the rings instead of replacing it.

Contact parameters (``ContactParams``): solref (0.005, 1) -- a time constant of 5 time steps,
critically damped: stiff enough that the cups sink about 10 um, soft enough for a stable
1 ms Euler step; solimp (0.95, 0.99, 0.001); cone elliptic (the pyramidal cone inscribes the
friction circle and would slip at mu / sqrt(2) diagonally); impratio 10 (friction rows 10x
stiffer than normal rows: static friction holds with negligible creep).

Cup bodies: origin at the centre of mass, axes parallel to the tray frame E, mass and inertia
(about the COM) from the scenario; the spheres sit at (x, y, rho - h_c) in the body frame.

Robot: its own geoms are switched out of collisions; Coulomb joint friction is removed (MuJoCo
treats frictionloss as a constraint); joint limits are switched off (the trajectory is inside
them). Each joint gets a tracking actuator (see replay.py): force = ctrl - kp q - (kv + d) qd,
with the joint's viscous friction d moved from dof_damping into the actuator (dof_damping = 0).
Why: MuJoCo's Euler integrator applies joint damping implicitly AFTER the constraint solve, so
a large damping makes the tray's integrated motion differ from the motion the contact forces
were solved for; measured, that alone made a cup creep 6 mm/s at 80 % of its friction limit.
With all velocity terms explicit the creep is 0.01 mm/s (the soft-contact regularisation).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from ..errors import field_error


@dataclasses.dataclass(frozen=True)
class ContactParams:
    """Simulation and contact parameters of the verification scene (every field has a default)."""

    timestep: float = 0.001
    """Integration step (s)."""
    n_ring: int = 8
    """Spheres per footprint ring (rim at r0 and inner ring at r0 / 3)."""
    sphere_radius: float = 0.0005
    """Radius of the footprint spheres (m); their lowest points lie in the footprint plane."""
    solref: tuple = (0.005, 1.0)
    """MuJoCo solref (time constant s, damping ratio) of the cup-tray contacts."""
    solimp: tuple = (0.95, 0.99, 0.001, 0.5, 2.0)
    """MuJoCo solimp of the cup-tray contacts."""
    impratio: float = 10.0
    """Ratio of frictional to normal constraint impedance (elliptic cones)."""
    cone: str = "elliptic"
    """Friction cone ('elliptic' or 'pyramidal')."""
    iterations: int = 30
    """Constraint solver (Newton) iterations."""
    ls_iterations: int = 20
    """Line-search iterations of the constraint solver."""
    tolerance: float = 1e-10
    """Constraint solver tolerance."""
    tracking_omega: float = 100.0
    """Bandwidth of the joint tracking loop (rad/s): kp = omega^2 M_jj, kv = 2 omega M_jj."""
    tray_thickness: float = 0.01
    """Thickness of the collision box under the tray surface (m)."""
    tray_half_extent_cap: float = 0.5
    """Half size (m) of the tray box along an axis where the scenario's tray extent is unbounded."""


@dataclasses.dataclass(frozen=True)
class Scene:
    """A compiled verification scene and the indices the replay and the metrics need."""

    model: Any
    """mujoco.MjModel of the scene (base case: the scenario's mu0 and masses)."""
    params: ContactParams
    """The parameters it was built with."""
    robot_qpos: np.ndarray
    """[n] qpos index of each robot joint."""
    robot_dof: np.ndarray
    """[n] dof index of each robot joint."""
    cup_qpos: np.ndarray
    """[k] first qpos index of each cup's free joint (pos 3, quat 4)."""
    cup_dof: np.ndarray
    """[k] first dof index of each cup's free joint."""
    cup_body: np.ndarray
    """[k] body id of each cup."""
    cup_geoms: np.ndarray
    """[k, 2 n_ring] geom ids of each cup's footprint spheres."""
    tray_geom: int
    """Geom id of the tray collision box."""
    kp: np.ndarray
    """[n] tracking stiffness per joint (N m / rad)."""
    kv: np.ndarray
    """[n] tracking damping per joint (N m s / rad), added to the joint damping."""
    sphere_offsets: np.ndarray
    """[2 n_ring, 2] (x, y) of the spheres relative to the footprint centre, in units of r0."""


def footprint_layout(n_ring: int) -> np.ndarray:
    """[2 n_ring, 2] sphere positions in units of r0: the rim ring, then the inner ring (r0 / 3),
    aligned, the first sphere of each ring on the +x axis of the tray frame."""
    ang = 2.0 * np.pi * np.arange(n_ring) / n_ring
    ring = np.stack([np.cos(ang), np.sin(ang)], axis=-1)
    return np.concatenate([ring, ring / 3.0])


def _quat(rot: np.ndarray) -> np.ndarray:
    import mujoco

    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.asarray(rot, dtype=float).flatten())
    return q


def _tray_box(extent: np.ndarray, params: ContactParams) -> tuple[np.ndarray, np.ndarray]:
    """(centre [3], half sizes [3]) of the tray box in frame E."""
    cap = params.tray_half_extent_cap
    lo = np.where(np.abs(extent[[0, 2]]) < 1e6, extent[[0, 2]], -cap)
    hi = np.where(np.abs(extent[[1, 3]]) < 1e6, extent[[1, 3]], cap)
    centre = np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, -params.tray_thickness / 2])
    half = np.array([(hi[0] - lo[0]) / 2, (hi[1] - lo[1]) / 2, params.tray_thickness / 2])
    return centre, half


def build_scene(scenario, params: ContactParams | None = None) -> Scene:
    """Compile the verification scene of ``scenario`` (see the module doc)."""
    import mujoco

    from ..dynamics.kinematics import tray_pose
    from ..model.loader import model_spec

    params = params or ContactParams()
    if params.cone not in ("elliptic", "pyramidal"):
        raise field_error("ContactParams.cone", params.cone, "'elliptic' or 'pyramidal'")
    if params.n_ring < 3:
        raise field_error("ContactParams.n_ring", params.n_ring, "an integer >= 3")
    if scenario.n_cups == 0:
        raise field_error("scenario.cups", [], "at least one cup to verify")
    robot = scenario.robot
    spec = model_spec(robot.source)
    spec.option.timestep = params.timestep
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_EULER
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC if params.cone == "elliptic" else mujoco.mjtCone.mjCONE_PYRAMIDAL
    spec.option.impratio = params.impratio
    spec.option.iterations = params.iterations
    spec.option.ls_iterations = params.ls_iterations
    spec.option.tolerance = params.tolerance
    spec.option.gravity = np.asarray(robot.gravity, dtype=float)
    for g in spec.geoms:
        g.contype = 0
        g.conaffinity = 0
    for name in robot.joint_names:
        j = spec.joint(name)
        j.frictionloss = 0.0
        j.limited = mujoco.mjtLimited.mjLIMITED_FALSE
        j.actfrclimited = mujoco.mjtLimited.mjLIMITED_FALSE
    for name in robot.joint_names:
        act = spec.add_actuator(name=f"verify_track_{name}", target=name)
        act.trntype = mujoco.mjtTrn.mjTRN_JOINT
        act.gaintype = mujoco.mjtGain.mjGAIN_FIXED
        act.biastype = mujoco.mjtBias.mjBIAS_AFFINE
        act.gainprm = np.array([1.0] + [0.0] * 9)
        act.biasprm = np.zeros(10)
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE
        act.forcelimited = mujoco.mjtLimited.mjLIMITED_FALSE

    tp, tr = np.asarray(robot.tray_pos, dtype=float), np.asarray(robot.tray_rot, dtype=float)
    ee = spec.body(robot.ee_link)
    centre, half = _tray_box(np.asarray(scenario.tray_extent, dtype=float), params)
    ee.add_geom(
        name="verify_tray", type=mujoco.mjtGeom.mjGEOM_BOX, size=half, pos=tp + tr @ centre, quat=_quat(tr),
        contype=1, conaffinity=0, condim=3, friction=np.zeros(3), solref=np.asarray(params.solref),
        solimp=np.asarray(params.solimp), rgba=np.array([0.7, 0.7, 0.75, 1.0]),
    )

    pose0 = tray_pose(robot, scenario.q0)
    r_e, o_e = np.asarray(pose0.rot), np.asarray(pose0.pos)
    layout = footprint_layout(params.n_ring)
    cups = scenario.cups
    rho = params.sphere_radius
    for i, cname in enumerate(scenario.cup_names):
        r0, h_c = float(cups.footprint_radius[i]), float(cups.com_height[i])
        if rho >= h_c:
            raise field_error(f"cups[{i}].com_height", h_c, f"above the footprint spheres' radius {rho} m")
        com = np.concatenate([np.asarray(cups.position[i], dtype=float), [h_c]])
        body = spec.worldbody.add_body(name=f"verify_cup_{cname}", pos=o_e + r_e @ com, quat=_quat(r_e))
        body.add_freejoint(name=f"verify_cup_{cname}_free")
        body.ipos = np.zeros(3)
        body.iquat = np.array([1.0, 0.0, 0.0, 0.0])
        body.mass = float(cups.mass[i])
        body.fullinertia = np.asarray(cups.inertia[i], dtype=float)[[0, 1, 2, 0, 0, 1], [0, 1, 2, 1, 2, 2]]
        body.explicitinertial = True
        for s, (x, y) in enumerate(layout):
            body.add_geom(
                name=f"verify_cup_{cname}_s{s}", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=np.array([rho, 0.0, 0.0]),
                pos=np.array([x * r0, y * r0, rho - h_c]), contype=2, conaffinity=1, condim=3,
                friction=np.array([float(cups.mu0[i]), 0.0, 0.0]), solref=np.asarray(params.solref),
                solimp=np.asarray(params.solimp), mass=0.0, rgba=np.array([0.2, 0.4, 0.9, 1.0]),
            )
    model = spec.compile()

    rq = np.array([model.jnt_qposadr[model.joint(n).id] for n in robot.joint_names])
    rd = np.array([model.jnt_dofadr[model.joint(n).id] for n in robot.joint_names])
    cq = np.array([model.jnt_qposadr[model.joint(f"verify_cup_{c}_free").id] for c in scenario.cup_names])
    cd = np.array([model.jnt_dofadr[model.joint(f"verify_cup_{c}_free").id] for c in scenario.cup_names])
    cb = np.array([model.body(f"verify_cup_{c}").id for c in scenario.cup_names])
    cg = np.array([[model.geom(f"verify_cup_{c}_s{s}").id for s in range(len(layout))] for c in scenario.cup_names])

    # tracking gains from the joint-space inertia at the start (robot diagonal, armature included)
    data = mujoco.MjData(model)
    data.qpos[rq] = np.asarray(scenario.q0, dtype=float)
    mujoco.mj_forward(model, data)
    full = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, full)
    mjj = np.diag(full)[rd]
    kp = params.tracking_omega**2 * mjj
    kv = 2.0 * params.tracking_omega * mjj
    damping = np.asarray(robot.damping, dtype=float)
    for j, name in enumerate(robot.joint_names):
        a = model.actuator(f"verify_track_{name}").id
        model.actuator_biasprm[a, 1] = -kp[j]
        model.actuator_biasprm[a, 2] = -(kv[j] + damping[j])
    model.dof_damping[rd] = 0.0
    return Scene(model, params, rq, rd, cq, cd, cb, cg, model.geom("verify_tray").id, kp, kv, layout)
