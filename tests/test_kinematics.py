"""Kinematics against C MuJoCo (mj_kinematics, mj_jac) and pytorch-kinematics, float64."""

import importlib.util

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from conftest import random_state
from isolated import run_oracle
from mujoco_oracle import qpos_indices, robot_model

import jaxwaiter as jw
from jaxwaiter.dynamics.kinematics import link_point_jacobian, tray_motion
from jaxwaiter.model.urdf import robot_to_urdf

N_STATES = 8


def _mj_data(model, robot, q, qd=None):
    d = mujoco.MjData(model)
    d.qpos[:] = model.qpos0
    d.qpos[qpos_indices(model, robot)] = q
    if qd is not None:
        d.qvel[:] = 0
        d.qvel[qpos_indices(model, robot)] = qd  # hinge/slide: qpos index == dof index here
    mujoco.mj_kinematics(model, d)
    mujoco.mj_comPos(model, d)
    return d


def _mj_point_jacobian(model, d, point, body, dofs):
    """MuJoCo's (jacp, jacr) of a world point on ``body``, restricted to the chain dofs."""
    jacp, jacr = np.zeros((3, model.nv)), np.zeros((3, model.nv))
    mujoco.mj_jac(model, d, jacp, jacr, point, body)
    return jacp[:, dofs], jacr[:, dofs]


def _mj_tray_point(model, d, robot, r_E):
    ee = model.body(robot.ee_link).id
    R_ee, p_ee = d.xmat[ee].reshape(3, 3), d.xpos[ee]
    R_t = R_ee @ np.asarray(robot.tray_rot)
    return R_t, p_ee + R_ee @ np.asarray(robot.tray_pos) + R_t @ r_E, ee


def test_link_and_tray_poses_match_mujoco(robot_case):
    name, ee, robot = robot_case
    model = robot_model(robot.source, ee)
    rng = np.random.default_rng(1)
    fk = jax.jit(jw.link_poses)
    tp = jax.jit(jw.tray_pose)
    for _ in range(N_STATES):
        q, _, _ = random_state(rng, robot)
        d = _mj_data(model, robot, q)
        poses = fk(robot, jnp.asarray(q))
        for j, link in enumerate(robot.link_names):
            b = model.body(link).id
            np.testing.assert_allclose(poses.pos[j], d.xpos[b], atol=1e-10)
            np.testing.assert_allclose(poses.rot[j], d.xmat[b].reshape(3, 3), atol=1e-10)
        R_t, p_t, _ = _mj_tray_point(model, d, robot, np.zeros(3))
        pose = tp(robot, jnp.asarray(q))
        np.testing.assert_allclose(pose.pos, p_t, atol=1e-10)
        np.testing.assert_allclose(pose.rot, R_t, atol=1e-10)


def test_tray_point_jacobian_matches_mj_jac(robot_case):
    name, ee, robot = robot_case
    model = robot_model(robot.source, ee)
    rng = np.random.default_rng(2)
    jac_fn = jax.jit(jw.tray_jacobian)
    dofs = qpos_indices(model, robot)
    for _ in range(N_STATES):
        q, _, _ = random_state(rng, robot)
        r_E = rng.uniform(-0.2, 0.2, 3)
        d = _mj_data(model, robot, q)
        _, point, body = _mj_tray_point(model, d, robot, r_E)
        jacp, jacr = _mj_point_jacobian(model, d, point, body, dofs)
        jac = jac_fn(robot, jnp.asarray(q), jnp.asarray(r_E))
        np.testing.assert_allclose(jac.pos, jacp, atol=1e-10)
        np.testing.assert_allclose(jac.rot, jacr, atol=1e-10)


def test_link_com_jacobian_matches_mj_jacbodycom(robot_case):
    name, ee, robot = robot_case
    model = robot_model(robot.source, ee)
    rng = np.random.default_rng(3)
    q, _, _ = random_state(rng, robot)
    d = _mj_data(model, robot, q)
    dofs = qpos_indices(model, robot)
    # the last joint's link: MuJoCo's own body of that name (unlumped) and a point on it
    j = robot.n_joints - 1
    b = model.body(robot.link_names[j]).id
    r_link = np.array([0.03, -0.02, 0.05])
    point = d.xpos[b] + d.xmat[b].reshape(3, 3) @ r_link
    jacp, jacr = _mj_point_jacobian(model, d, point, b, dofs)
    jac = link_point_jacobian(robot, jnp.asarray(q), j, jnp.asarray(r_link))
    np.testing.assert_allclose(jac.pos, jacp, atol=1e-10)
    np.testing.assert_allclose(jac.rot, jacr, atol=1e-10)


def test_tray_point_velocity_and_acceleration_by_central_differences(robot_case):
    """v = J qd (MuJoCo's Jacobian) and a = dv/dt along q(t) = q + qd t + qdd t^2 / 2."""
    name, ee, robot = robot_case
    model = robot_model(robot.source, ee)
    rng = np.random.default_rng(4)
    motion = jax.jit(jw.tray_point_motion)
    dofs = qpos_indices(model, robot)

    def mj_velocity(q, qd, r_E):
        d = _mj_data(model, robot, q)
        _, point, body = _mj_tray_point(model, d, robot, r_E)
        jacp, jacr = _mj_point_jacobian(model, d, point, body, dofs)
        return jacp @ qd, jacr @ qd

    for _ in range(4):
        q, qd, qdd = random_state(rng, robot)
        r_E = rng.uniform(-0.2, 0.2, 3)
        pm = motion(robot, jnp.asarray(q), jnp.asarray(qd), jnp.asarray(qdd), jnp.asarray(r_E))
        v0, _ = mj_velocity(q, qd, r_E)
        np.testing.assert_allclose(pm.vel, v0, atol=1e-10)
        h = 1e-5
        vp, wp = mj_velocity(q + qd * h + qdd * h * h / 2, qd + qdd * h, r_E)
        vm, wm = mj_velocity(q - qd * h + qdd * h * h / 2, qd - qdd * h, r_E)
        np.testing.assert_allclose(pm.acc, (vp - vm) / (2 * h), atol=1e-6)
        fm = tray_motion(robot, jnp.asarray(q), jnp.asarray(qd), jnp.asarray(qdd))
        np.testing.assert_allclose(fm.alpha, (wp - wm) / (2 * h), atol=1e-6)


def test_kinematics_against_pytorch_kinematics(robot_case, tmp_path):
    if importlib.util.find_spec("pytorch_kinematics") is None:
        pytest.skip("pytorch-kinematics is not installed")
    name, ee, robot = robot_case
    urdf = robot_to_urdf(robot)
    rng = np.random.default_rng(5)
    qs = np.stack([random_state(rng, robot)[0] for _ in range(N_STATES)])
    # PyTorch runs in its own process (tests/isolated.py says why)
    ref = run_oracle("pk_chain.py", urdf=urdf, ee="tray_frame", qs=qs)
    assert list(ref["joint_names"]) == list(robot.joint_names)
    mats, jacs = ref["mats"], ref["jacs"]
    for i, q in enumerate(qs):
        pose = jw.tray_pose(robot, jnp.asarray(q))
        np.testing.assert_allclose(pose.pos, mats[i, :3, 3], atol=1e-10)
        np.testing.assert_allclose(pose.rot, mats[i, :3, :3], atol=1e-10)
        jac = jw.tray_jacobian(robot, jnp.asarray(q))
        np.testing.assert_allclose(jac.pos, jacs[i, :3], atol=1e-10)
        np.testing.assert_allclose(jac.rot, jacs[i, 3:], atol=1e-10)


def test_kinematics_vmap_and_grad_work(robot_case):
    _, _, robot = robot_case
    rng = np.random.default_rng(6)
    qs = jnp.asarray(np.stack([random_state(rng, robot)[0] for _ in range(5)]))
    batched = jax.vmap(lambda q: jw.tray_pose(robot, q).pos)(qs)
    assert batched.shape == (5, 3)
    # d(tray position)/dq by autodiff equals the Jacobian
    jac_ad = jax.jacfwd(lambda q: jw.tray_pose(robot, q).pos)(qs[0])
    np.testing.assert_allclose(jac_ad, jw.tray_jacobian(robot, qs[0]).pos, atol=1e-12)
