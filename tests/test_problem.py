"""The OCP's building blocks: shared Newton-Euler pass, exact integrator, interpolation."""

import jax
import jax.numpy as jnp
import numpy as np

import jaxwaiter as jw
from jaxwaiter.problem import integrator_matrices, interpolate, torques_and_wrenches


def test_torques_and_wrenches_equal_the_separate_routines():
    scen = jw.load_scenario("paper")
    rng = np.random.default_rng(5)
    for _ in range(3):
        q = np.asarray(scen.q0) + rng.uniform(-0.5, 0.5, 6)
        qd, qdd = rng.uniform(-2, 2, 6), rng.uniform(-5, 5, 6)
        tau, w = torques_and_wrenches(scen, jnp.asarray(q), jnp.asarray(qd), jnp.asarray(qdd))
        tau_ref = jw.inverse_dynamics_with_objects(scen.robot, scen.cups, q, qd, qdd, route="jacobian")
        w_ref = jw.contact_wrenches_tray(scen.robot, scen.cups, q, qd, qdd)
        np.testing.assert_allclose(tau, tau_ref, rtol=1e-12, atol=1e-10)
        np.testing.assert_allclose(w, w_ref, rtol=1e-12, atol=1e-12)


def test_normalised_integrator_is_exact_and_interpolation_consistent():
    """One step of A, B equals the closed-form cubic in normalised time, and interpolate()
    at theta = 1 equals the step."""
    n, N = 2, 7
    a, b = integrator_matrices(n, N)
    rng = np.random.default_rng(0)
    s = jnp.asarray(np.concatenate([rng.normal(size=3 * n), [1.3]]))
    v = jnp.asarray(rng.normal(size=n))
    d = 1.0 / N
    q, qp, qpp = s[:n], s[n : 2 * n], s[2 * n : 3 * n]
    np.testing.assert_allclose((a @ s + b @ v)[:n], q + d * qp + d * d / 2 * qpp + d**3 / 6 * v, rtol=1e-14)
    np.testing.assert_allclose(interpolate(s, v, 1.0, N), a @ s + b @ v, rtol=1e-14)
    # derivative of the interpolated position w.r.t. theta is q' / N
    dq = jax.jacfwd(lambda th: interpolate(s, v, th, N)[:n])(0.0)
    np.testing.assert_allclose(dq, qp / N, rtol=1e-12)


def test_time_scaled_node_constraints_equal_a_newton_euler_pass_per_final_time():
    """The initial guess's shortcut (``problem.time_scaling``): rigid-body torques and cup
    wrenches G + K / t_e^2 from two Newton-Euler passes, armature and (nonlinear, Coulomb)
    friction per t_e, equal the full node constraints of the slowed path, for a random
    non-trivial path of the paper robot, with cups, point to point and path following."""
    from jaxwaiter.problem import node_constraints, time_scaled_node_constraints, time_scaling

    base = jw.load_scenario("paper")
    rng = np.random.default_rng(11)
    for scen in (base, base.replace(path_following=True)):
        m = 1 if scen.path_following else 6
        s1 = np.concatenate([rng.normal(size=(base.N + 1, 3 * m)), np.ones((base.N + 1, 1))], axis=1)
        if not scen.path_following:
            s1[:, :m] += np.asarray(base.q0)
        ts = time_scaling(scen, jnp.asarray(s1))
        for t_e in (0.4, 1.7, 23.0):
            x = jnp.asarray(s1).at[:, 3 * m].set(t_e)
            ref = jax.vmap(lambda xx: node_constraints(scen, xx))(x)
            got = time_scaled_node_constraints(scen, ts, jnp.asarray(t_e))
            assert float(jnp.max(jnp.abs(ref))) > 1.0  # a motion fast enough to load the rows
            np.testing.assert_allclose(got, ref, rtol=1e-11, atol=1e-11)
