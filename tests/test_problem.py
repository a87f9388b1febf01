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
