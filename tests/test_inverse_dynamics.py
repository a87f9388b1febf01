"""Inverse dynamics against C MuJoCo (mj_inverse, mj_rne), with and without welded cups."""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from conftest import random_state
from mujoco_oracle import dof_indices, qpos_indices, robot_model

import jaxwaiter as jw
from jaxwaiter.dynamics.inverse_dynamics import rigid_body_torques

N_STATES = 8


def _cups(n=3):
    return jw.stack_cups(
        [
            jw.make_cup([0.12 + 0.03 * i, -0.06 + 0.05 * i], 0.12 + 0.2 * i, 0.025 + 0.005 * i, 0.5, height=0.06 + 0.03 * i)
            for i in range(n)
        ]
    )


def _mj_inverse(model, robot, q, qd, qdd):
    d = mujoco.MjData(model)
    d.qpos[:] = model.qpos0
    d.qpos[qpos_indices(model, robot)] = q
    d.qvel[:] = 0
    d.qacc[:] = 0
    dofs = dof_indices(model, robot)
    d.qvel[dofs] = qd
    d.qacc[dofs] = qdd
    mujoco.mj_inverse(model, d)
    return d.qfrc_inverse[dofs].copy(), d


def _rel_err(a, b):
    return np.max(np.abs(np.asarray(a) - b)) / max(1.0, np.max(np.abs(b)))


def test_inverse_dynamics_matches_mj_inverse(robot_case):
    """tau = M qdd + C qd + G + armature qdd + damping qd (MuJoCo's qfrc_inverse)."""
    name, ee, robot = robot_case
    model = robot_model(robot.source, ee)
    # give every joint armature and damping so both terms are exercised
    dofs = dof_indices(model, robot)
    arm = np.linspace(0.05, 0.6, robot.n_joints)
    damp = np.linspace(0.3, 4.0, robot.n_joints)
    model.dof_armature[dofs] = arm
    model.dof_damping[dofs] = damp
    from dataclasses import replace

    robot = replace(robot, armature=jnp.asarray(arm), damping=jnp.asarray(damp), coulomb=jnp.zeros(robot.n_joints))
    rng = np.random.default_rng(11)
    f = jax.jit(jw.inverse_dynamics)
    for _ in range(N_STATES):
        q, qd, qdd = random_state(rng, robot)
        ref, _ = _mj_inverse(model, robot, q, qd, qdd)
        tau = f(robot, jnp.asarray(q), jnp.asarray(qd), jnp.asarray(qdd))
        assert _rel_err(tau, ref) <= 1e-8, (tau, ref)


def test_rigid_body_torques_match_mj_rne(robot_case):
    """Bias (qdd = 0) and full RNE against mj_rne on MuJoCo's own model (no armature)."""
    name, ee, robot = robot_case
    model = robot_model(robot.source, ee)
    rng = np.random.default_rng(12)
    dofs = dof_indices(model, robot)
    for _ in range(4):
        q, qd, qdd = random_state(rng, robot)
        d = mujoco.MjData(model)
        d.qpos[:] = model.qpos0
        d.qpos[qpos_indices(model, robot)] = q
        d.qvel[:] = 0
        d.qvel[dofs] = qd
        d.qacc[:] = 0
        d.qacc[dofs] = qdd
        mujoco.mj_fwdPosition(model, d)
        mujoco.mj_fwdVelocity(model, d)
        out = np.zeros(model.nv)
        mujoco.mj_rne(model, d, 1, out)
        tau = rigid_body_torques(robot, jnp.asarray(q), jnp.asarray(qd), jnp.asarray(qdd))
        assert _rel_err(tau, out[dofs]) <= 1e-8
        # the mass matrix from mj_fullM against the Jacobian of our torques w.r.t. qdd
        full = np.zeros((model.nv, model.nv))
        mujoco.mj_fullM(model, d, full)
        m_ours = jax.jacfwd(lambda a: rigid_body_torques(robot, jnp.asarray(q), jnp.asarray(qd), a))(jnp.asarray(qdd))
        np.testing.assert_allclose(m_ours, full[np.ix_(dofs, dofs)] - np.diag(model.dof_armature[dofs]), atol=1e-9)


def test_welded_cups_match_mujoco_and_both_routes_agree(robot_case):
    name, ee, robot = robot_case
    cups = _cups(3)
    model = robot_model(robot.source, ee, robot=robot, cups=cups)
    from dataclasses import replace

    robot = replace(robot, coulomb=jnp.zeros(robot.n_joints))
    rng = np.random.default_rng(13)
    f_jac = jax.jit(lambda r, c, q, qd, qdd: jw.inverse_dynamics_with_objects(r, c, q, qd, qdd, route="jacobian"))
    f_in = jax.jit(lambda r, c, q, qd, qdd: jw.inverse_dynamics_with_objects(r, c, q, qd, qdd, route="inertia"))
    for _ in range(N_STATES):
        q, qd, qdd = random_state(rng, robot)
        args = (robot, cups, jnp.asarray(q), jnp.asarray(qd), jnp.asarray(qdd))
        t_jac, t_in = f_jac(*args), f_in(*args)
        ref, _ = _mj_inverse(model, robot, q, qd, qdd)
        assert _rel_err(t_in, ref) <= 1e-8
        assert _rel_err(t_jac, ref) <= 1e-8
        assert np.max(np.abs(np.asarray(t_jac) - np.asarray(t_in))) <= 1e-10
        # the cups matter: without them the torques differ
        t_none = jw.inverse_dynamics(robot, *args[2:])
        assert np.max(np.abs(np.asarray(t_none) - ref)) > 1e-3


def test_coulomb_friction_is_smooth_tanh():
    robot = jw.load_robot("rx160", ee_link="tray")
    q = jnp.asarray([0.1, 0.3, -0.2, 0.4, 0.2, 0.1])
    qdd = jnp.zeros(6)
    eps = float(robot.coulomb_eps)
    for speed in (0.0, 0.5 * eps, 10 * eps, -3.0):
        qd = jnp.full(6, speed)
        tau = jw.inverse_dynamics(robot, q, qd, qdd)
        tau0 = rigid_body_torques(robot, q, qd, qdd) + robot.damping * qd
        np.testing.assert_allclose(tau - tau0, robot.coulomb * np.tanh(speed / eps), atol=1e-10)
    # its derivative at qd = 0 is finite (c / eps) -- smooth for the solver
    g = jax.jacfwd(lambda v: jw.joint_friction(robot, v))(jnp.zeros(6))
    np.testing.assert_allclose(np.diag(g), robot.damping + robot.coulomb / eps, rtol=1e-12)
