"""Replay with flexible joints: C MuJoCo simulates the arm whose links are driven through
spring-dampers by the planned motor trajectory, and the cups then ride on the link-side tray.

The arm (the scenario's robot file, loaded by MuJoCo) carries the tray and the cups as rigid
bodies on its EE link. Each joint gets two actuators: a position actuator (kp = K, reference
q_m(t)) and a velocity actuator (kv = D, reference qd_m(t)), whose sum is the spring-damper
torque K (q_m - q_l) + D (qd_m - qd_l) between motor and link. The joints' own damping,
friction loss and armature are removed: they act on the motor side, which follows the plan.
The joints' actuator force ranges are lifted too (the spring's torque is not limited by the
motor's rating; the plan's torque rows are). Gravity, Coriolis and inertia coupling of the links are MuJoCo's. The arm first settles at rest
at q0 (its static sag), then plays the plan, then the motors hold qe.

The simulated link positions then drive the tray of the cup scene exactly as ``replay`` does
for the rigid plan (patch wrenches from jaxwaiter's forward kinematics of q_l), so the two
replays differ only in the tray motion.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from .._pytree import replace
from . import replay as _replay


def compliant_arm_model(scenario, compliance, timestep: float):
    """MjModel of the arm with the cups rigidly on its EE link and spring-damper actuators."""
    import mujoco

    robot = scenario.robot
    spec = mujoco.MjSpec.from_file(robot.source)
    spec.compiler.fusestatic = False  # keep the EE body of a URDF's fixed joint
    spec.option.timestep = timestep
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.gravity = np.asarray(robot.gravity, dtype=float)
    names = list(robot.joint_names)
    for j in spec.joints:
        if j.name in names:
            for attr in ("damping", "frictionloss", "armature"):
                old = getattr(j, attr)
                setattr(j, attr, np.zeros_like(np.asarray(old, dtype=float)) if np.ndim(old) else 0.0)
            j.actfrclimited = mujoco.mjtLimited.mjLIMITED_FALSE  # the spring's torque is not the motor's
    ee = spec.body(robot.ee_link)  # the EE body; frame E at (tray_pos, tray_rot) in it
    rot, pos = np.asarray(robot.tray_rot, dtype=float), np.asarray(robot.tray_pos, dtype=float)
    cups = scenario.cups
    for i in range(scenario.n_cups):
        com_e = np.array([*np.asarray(cups.position[i]), float(cups.com_height[i])])
        b = ee.add_body()
        b.name = f"rigid_cup_{i}"
        b.pos = pos + rot @ com_e
        b.mass = float(cups.mass[i])
        b.fullinertia = _full(rot @ np.asarray(cups.inertia[i]) @ rot.T)
        b.ipos = np.zeros(3)  # the centre of mass at the body's origin
        b.iquat = np.array([1.0, 0.0, 0.0, 0.0])
        b.explicitinertial = True
    K = np.asarray(compliance.stiffness, dtype=float)
    D = np.asarray(compliance.damping, dtype=float)
    for i, name in enumerate(names):  # K (q_m - q_l) + D (q_m' - q_l'): a spring and a damper per joint
        for kind in ("spring", "damper"):
            a = spec.add_actuator()
            a.name = f"{kind}_{name}"
            a.target = name
            a.trntype = mujoco.mjtTrn.mjTRN_JOINT
            if kind == "spring":
                a.set_to_position(kp=float(K[i]))
            else:
                a.set_to_velocity(kv=float(D[i]))
            a.ctrllimited = False
            a.forcelimited = False
    model = spec.compile()
    qadr = np.array([model.jnt_qposadr[model.joint(nm).id] for nm in names])
    dadr = np.array([model.jnt_dofadr[model.joint(nm).id] for nm in names])
    return model, qadr, dadr


def _full(i3):
    return [i3[0, 0], i3[1, 1], i3[2, 2], i3[0, 1], i3[0, 2], i3[1, 2]]


def link_trajectory(scenario, compliance, traj: _replay.Trajectory, t: np.ndarray, settle: float, timestep: float):
    """(q_l [S, n], qd_l [S, n]) simulated link motion at the step times t = j timestep (t_0 = 0),
    the plan starting at ``settle``; during the settle phase the arm sags to rest at q0 (from
    the static deflection, so it starts nearly at rest)."""
    import mujoco

    from ..dynamics.compliance import static_deflection

    model, qadr, dadr = compliant_arm_model(scenario, compliance, timestep)
    data = mujoco.MjData(model)
    q0 = np.asarray(scenario.q0, dtype=float)
    data.qpos[qadr] = q0 - static_deflection(scenario.robot, scenario.cups, compliance.stiffness, q0)
    # the motor reference at the middle of each step (MuJoCo holds the controls over a step)
    ref = jax.jit(jax.vmap(lambda tt: _replay.reference(traj, 1.0, tt, settle)))(jnp.asarray(t + 0.5 * timestep))
    qm, qdm = np.asarray(ref[0]), np.asarray(ref[1])
    n = len(qadr)
    q_l = np.zeros((len(t), n))
    qd_l = np.zeros((len(t), n))
    for j in range(len(t)):
        q_l[j], qd_l[j] = data.qpos[qadr], data.qvel[dadr]
        data.ctrl[0::2] = qm[j]
        data.ctrl[1::2] = qdm[j]
        mujoco.mj_step(model, data)
    return q_l, qd_l


@jax.jit
def _poses(robot, q):
    from ..dynamics.kinematics import tray_pose

    p = jax.vmap(lambda x: tray_pose(robot, x))(q)
    return p.rot, p.pos


def _replay_flexible(scenario, solution, compliance, params, settle: float, tail: float) -> dict:
    """The replay's pieces: the link trajectory, the cup scene and its C MuJoCo roll-out."""
    from . import cpu
    from .scene import ContactParams, build_scene

    params = params or ContactParams()
    scene = build_scene(scenario, params)
    dt = params.timestep
    traj = _replay.trajectory_from_solution(solution)
    t_e = float(np.asarray(traj.time)[-1])
    T = int(np.ceil((settle + t_e + tail) / dt))
    t = np.arange(T + 1) * dt
    q_l, qd_l = link_trajectory(scenario, compliance, traj, t, settle, dt)
    # the tray holds its pose during the settle phase (the cups settle into the soft contact),
    # exactly as the rigid replay, and follows the simulated link motion afterwards
    i0 = round(settle / dt)
    q_l[:i0] = q_l[i0]
    qd_l[:i0] = 0.0
    rot, pos = (np.asarray(x) for x in _poses(scenario.robot, jnp.asarray(q_l)))
    cases = _replay.Cases(mu=np.asarray(scenario.cups.mu0)[None], mass=np.asarray(scenario.cups.mass)[None],
                          position=np.asarray(scenario.cups.position)[None], scale=np.ones(1))
    cups = _replay.case_cups(scenario, jax.tree_util.tree_map(jnp.asarray, cases), 0)
    x = np.asarray(_replay.patch_origins(jnp.asarray(rot), jnp.asarray(pos), cups))
    w = np.asarray(_replay._wrench_series(jnp.asarray(rot), jnp.asarray(x), cups, jnp.asarray(scenario.robot.gravity), dt,
                                          scene.params.patch_mass, scene.params.patch_inertia))[:T]
    ctrl = _replay.xfrc_controls(scene, w[None])
    fields = _replay.case_model_fields(scene, scenario, cases)
    qpos0 = _replay.initial_qpos(scene, replace(scenario, q0=jnp.asarray(q_l[0])), cases)  # on the sagged tray
    qpos_all, qvel_all = cpu.rollout(scene.model, fields, qpos0, ctrl, nthread=1)
    return dict(scene=scene, traj=traj, t_e=t_e, T=T, t=t, dt=dt, i0=i0, q_l=q_l, qd_l=qd_l, cases=cases, cups=cups,
                ctrl=ctrl, fields=fields, qpos=qpos_all, qvel=qvel_all)


def verify_compliant(scenario, solution, compliance, *, params=None, settle: float = 0.5, tail: float = 1.0):
    """Replay ``solution`` (its joint trajectory is the motor plan) on the compliant arm in C
    MuJoCo with free cups on the link-side tray. Returns a dict: slip_mm [k], tilt_deg [k],
    lift_mm [k], twist_deg [k], fallen [k] (``metrics.summarize``), friction_demand [k] (the
    largest |f_t| / f_n of each cup carried rigidly on the simulated link-side tray motion, from
    the start of the plan to the end of the replay: the friction coefficient it needs), the
    link trajectory and the largest link deflection."""
    from . import metrics as _metrics

    r = _replay_flexible(scenario, solution, compliance, params, settle, tail)
    i0, t, dt = r["i0"], r["t"], r["dt"]
    motion = _metrics.cup_motion(r["scene"], scenario, r["qpos"], i0)
    summary = _metrics.summarize(scenario, motion, i0, r["cases"].position)
    out = {key: np.asarray(v)[0] for key, v in summary.items()}
    q_l, qd_l = r["q_l"], r["qd_l"]
    wm = _metrics.model_wrench(scenario.robot, r["cups"], q_l[i0:], qd_l[i0:], np.gradient(qd_l, dt, axis=0)[i0:])
    demand = np.linalg.norm(wm[..., :2], axis=-1) / np.maximum(wm[..., 2], 1e-12)
    qm = np.asarray(jax.vmap(lambda tt: _replay.reference(r["traj"], 1.0, tt, settle)[0])(jnp.asarray(t)))
    out.update(time=t - settle, q_link=q_l, qd_link=qd_l, q_motor=qm, friction_demand=np.max(demand, axis=0),
               max_deflection=float(np.max(np.abs((qm - q_l)[i0:] - (qm - q_l)[i0]))), t_e=r["t_e"],
               slip_t_mm=1e3 * motion["slip"][0, i0:])
    return out


def verification(scenario, solution, compliance=None, *, params=None, settle: float = 0.5, tail: float = 1.0, wrench_every: int = 10):
    """``verify_compliant`` (the scenario's ``compliance`` unless given) as an
    ``api.Verification`` of the nominal case, its contact wrenches MuJoCo's against the model's
    wrench of the simulated link-side motion (what ``jaxwaiter verify`` reports)."""
    from . import cpu
    from . import metrics as _metrics
    from .api import Verification

    comp = compliance if compliance is not None else scenario.compliance
    r = _replay_flexible(scenario, solution, comp, params, settle, tail)
    i0, dt, T = r["i0"], r["dt"], r["T"]
    motion = _metrics.cup_motion(r["scene"], scenario, r["qpos"], i0)
    summary = _metrics.summarize(scenario, motion, i0, r["cases"].position)
    idx = np.arange(i0, T, wrench_every)
    w_sim = cpu.contact_wrench(r["scene"].model, r["fields"], r["scene"], r["qpos"][0][idx], r["qvel"][0][idx], r["ctrl"][0, idx], 0)
    qdd_l = np.gradient(r["qd_l"], dt, axis=0)
    w_model = _metrics.model_wrench(scenario.robot, r["cups"], r["q_l"][idx], r["qd_l"][idx], qdd_l[idx])
    cups = r["cups"]
    f_rms, m_rms = _metrics.wrench_errors(w_sim, w_model, np.asarray(cups.mass), np.asarray(cups.footprint_radius))
    return Verification(
        cases=r["cases"], **summary, time=(np.arange(r["qpos"].shape[1]) * dt - settle)[i0:], slip_t_mm=1e3 * motion["slip"][:, i0:],
        wrench_time=idx * dt - settle, wrench_sim=w_sim, wrench_model=w_model, force_rms=f_rms, moment_rms=m_rms,
        wrench_case=0, backend="cpu", cup_names=tuple(scenario.cup_names), axes=(), t_e=r["t_e"],
    )
