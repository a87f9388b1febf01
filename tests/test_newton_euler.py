"""The component-form Newton-Euler of the solver's hot path (dynamics/newton_euler.py) against
C MuJoCo (mj_inverse with welded cups) and against the array routines (torques, cup wrenches
and their first and second derivatives), for the three arms, a slide joint and a hinge whose
axis does not pass through its link's origin."""

import jax
import jax.numpy as jnp
import numpy as np
from conftest import random_state
from mujoco_oracle import robot_model
from test_inverse_dynamics import _cups, _mj_inverse, _rel_err
from test_verification import one_joint_scenario

import jaxwaiter as jw
from dataclasses import replace
from jaxwaiter.dynamics.inverse_dynamics import rigid_body_torques
from jaxwaiter.dynamics.newton_euler import rnea_with_cups, tray_point_specific_force, weighted_hessian
from jaxwaiter.liquid.trajectory import specific_force


def _reference(robot, cups, q, qd, qdd):
    tau = rigid_body_torques(robot, q, qd, qdd, cups)
    return tau, jw.contact_wrenches_tray(robot, cups, q, qd, qdd)


def test_component_newton_euler_matches_mujoco_and_the_array_routines(robot_case):
    name, ee, robot = robot_case
    cups = _cups(3)
    model = robot_model(robot.source, ee, robot=robot, cups=cups)
    # MuJoCo's qfrc_inverse has the model file's armature and damping, no Coulomb friction
    robot = replace(robot, coulomb=jnp.zeros(robot.n_joints))
    rng = np.random.default_rng(21)
    f = jax.jit(rnea_with_cups)
    for _ in range(4):
        q, qd, qdd = (jnp.asarray(x) for x in random_state(rng, robot))
        tau, wrench = f(robot, cups, q, qd, qdd)
        ref, _ = _mj_inverse(model, robot, np.asarray(q), np.asarray(qd), np.asarray(qdd))
        assert _rel_err(tau + robot.armature * qdd + robot.damping * qd, ref) <= 1e-8
        tau_a, wrench_a = _reference(robot, cups, q, qd, qdd)
        np.testing.assert_allclose(tau, tau_a, rtol=1e-11, atol=1e-10)
        np.testing.assert_allclose(wrench, wrench_a, rtol=1e-11, atol=1e-12)
        # the slosh model's drive from the forward pass alone, against the array kinematics
        r_e = jnp.asarray([0.04, -0.03, 0.05])
        np.testing.assert_allclose(jax.jit(tray_point_specific_force)(robot, q, qd, qdd, r_e),
                                   specific_force(robot, q, qd, qdd, r_e), rtol=1e-11, atol=1e-11)


def test_component_newton_euler_derivatives_equal_the_array_routines():
    """Jacobian and the Hessian of a weighted sum in (q, qd, qdd): what the solver uses."""
    robot = jw.load_robot("ur5e", ee_link="tray", tray_offset=([0.01, -0.02, 0.015], [0.05, -0.1, 0.3]))
    cups = _cups(2)
    rng = np.random.default_rng(22)
    q, qd, qdd = (jnp.asarray(x) for x in random_state(rng, robot))
    p = jnp.concatenate([q, qd, qdd])
    n = robot.n_joints
    w = jnp.asarray(rng.normal(size=n + 12))

    def flat(fun):
        def g(pp):
            tau, wrench = fun(robot, cups, pp[:n], pp[n : 2 * n], pp[2 * n :])
            return jnp.concatenate([tau, wrench.reshape(-1)])

        return g

    new, old = flat(rnea_with_cups), flat(_reference)
    np.testing.assert_allclose(jax.jacfwd(new)(p), jax.jacfwd(old)(p), rtol=1e-10, atol=1e-10)
    h_new = jax.hessian(lambda pp: jnp.dot(w, new(pp)))(p)
    h_old = jax.hessian(lambda pp: jnp.dot(w, old(pp)))(p)
    np.testing.assert_allclose(h_new, h_old, rtol=1e-10, atol=1e-9)
    # the solver's curvature: central differences of the exact gradient (weighted_hessian),
    # against autodiff of the array routines; a wrong block, step or sign shows up far above 1e-8
    h_fd = weighted_hessian(new, p, w, n)
    scale = float(jnp.max(jnp.abs(h_old)))
    np.testing.assert_allclose(h_fd, h_old, rtol=0.0, atol=1e-8 * scale)
    assert float(jnp.max(jnp.abs(h_old[2 * n :, 2 * n :]))) == 0.0  # affine in qdd: the block left zero is zero


def test_slide_joint_and_offset_hinge(tmp_path):
    """A slide joint (along x) and a hinge about an axis off the link origin (anchor moved), each
    against the array routines; the slide case also against f = m a in closed form."""
    cup = {"mass": 0.4, "footprint_radius": 0.03, "mu0": 0.5, "height": 0.1}
    scen = one_joint_scenario(tmp_path, cup, jtype="slide", axis="1 0 0")
    robot, cups = scen.robot, scen.cups
    q, qd, qdd = jnp.asarray([0.2]), jnp.asarray([0.7]), jnp.asarray([3.0])
    tau, wrench = rnea_with_cups(robot, cups, q, qd, qdd)
    tau_a, wrench_a = _reference(robot, cups, q, qd, qdd)
    np.testing.assert_allclose(tau, tau_a, rtol=1e-12)
    np.testing.assert_allclose(wrench, wrench_a, rtol=1e-12, atol=1e-12)
    total_mass = float(np.sum(robot.mass) + np.sum(cups.mass))
    np.testing.assert_allclose(tau[0], total_mass * 3.0, rtol=1e-12)  # f = m a along the slide
    np.testing.assert_allclose(wrench[0, 0], 0.4 * 3.0, rtol=1e-12)  # the cup: f_t = m a

    hinge = one_joint_scenario(tmp_path, cup, jtype="hinge", axis="0 0 1")
    robot = replace(hinge.robot, joint_axes=((0.6, 0.0, 0.8),), joint_anchor=jnp.asarray([[0.1, -0.2, 0.05]]))
    for args in ((q, qd, qdd), (-q, 2 * qd, -qdd)):
        tau, wrench = rnea_with_cups(robot, hinge.cups, *args)
        tau_a, wrench_a = _reference(robot, hinge.cups, *args)
        np.testing.assert_allclose(tau, tau_a, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(wrench, wrench_a, rtol=1e-12, atol=1e-12)
