"""The Riccati recursion against the dense KKT system of the same equality-constrained QP, and
a second back-substitution (the interior point's corrector) against a fresh solve; with
constant and with per-stage dynamics matrices, and a free set of initial components."""

import jax.numpy as jnp
import numpy as np

from jaxwaiter.solver.riccati import QuadraticModel, back_substitute, factorize, solve_step

from dense_kkt import dense_step

NS, NV, N, N_FIXED = 4, 2, 5, 3


def _problem(seed):
    rng = np.random.default_rng(seed)
    h = rng.normal(size=(N + 1, NS + NV, NS + NV))
    h = h @ np.swapaxes(h, 1, 2) + 0.5 * np.eye(NS + NV)  # stage Hessians, positive definite
    model = QuadraticModel(
        jnp.asarray(h[:, :NS, :NS]), jnp.asarray(h[:-1, :NS, NS:]), jnp.asarray(h[:-1, NS:, NS:]),
        jnp.asarray(rng.normal(size=(N + 1, NS))), jnp.asarray(rng.normal(size=(N, NV))),
    )
    a = jnp.asarray(np.eye(NS) + 0.3 * rng.normal(size=(NS, NS)))
    b = jnp.asarray(rng.normal(size=(NS, NV)))
    defects = jnp.asarray(0.1 * rng.normal(size=(N, NS)))
    ds0_fixed = jnp.asarray(rng.normal(size=N_FIXED))
    reg_v, reg_free = jnp.asarray(rng.uniform(0.1, 1.0, NV)), jnp.asarray(rng.uniform(0.1, 1.0, NS - N_FIXED))
    return model, a, b, defects, ds0_fixed, reg_v, reg_free


def _dense(model, a, b, defects, ds0_fixed, reg_v, reg_free, free=None):
    """The dense KKT reference; ``free``: the free initial components (None: those from N_FIXED on)."""
    return dense_step(model, a, b, defects, ds0_fixed, reg_v, reg_free, np.arange(N_FIXED, NS) if free is None else free)


def test_riccati_step_equals_the_dense_kkt_solution():
    model, a, b, defects, ds0_fixed, reg_v, reg_free = _problem(0)
    step = solve_step(model, a, b, defects, ds0_fixed, N_FIXED, reg_v, reg_free)
    ds, dv = _dense(model, a, b, defects, ds0_fixed, reg_v, reg_free)
    np.testing.assert_allclose(step.ds, ds, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(step.dv, dv, rtol=1e-10, atol=1e-10)


def test_back_substitution_with_a_new_gradient_reuses_the_factorization():
    """The corrector's solve: the same Hessians, other gradients."""
    model, a, b, defects, ds0_fixed, reg_v, reg_free = _problem(1)
    fac = factorize(model, a, b, N_FIXED, reg_v, reg_free)
    rng = np.random.default_rng(2)
    g_s, g_v = jnp.asarray(rng.normal(size=model.g_s.shape)), jnp.asarray(rng.normal(size=model.g_v.shape))
    step = back_substitute(fac, g_s, g_v, a, b, defects, ds0_fixed, N_FIXED)
    ds, dv = _dense(model._replace(g_s=g_s, g_v=g_v), a, b, defects, ds0_fixed, reg_v, reg_free)
    np.testing.assert_allclose(step.ds, ds, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(step.dv, dv, rtol=1e-10, atol=1e-10)


def test_per_stage_dynamics_and_a_free_set_equal_the_dense_kkt_solution():
    """A nonlinear step linearised per interval (A_k, B_k) and an initial state whose free
    component sits between fixed ones (t_e before extra states): both Riccati paths against the
    dense solve; a stage index or a fixed/free mix-up shows up."""
    model, _, _, defects, _, reg_v, _ = _problem(3)
    rng = np.random.default_rng(4)
    a = jnp.asarray(np.eye(NS)[None] + 0.3 * rng.normal(size=(N, NS, NS)))
    b = jnp.asarray(rng.normal(size=(N, NS, NV)))
    free = (1,)
    ds0_fixed = jnp.asarray(rng.normal(size=NS - 1))
    reg_free = jnp.asarray([0.4])
    step = solve_step(model, a, b, defects, ds0_fixed, N_FIXED, reg_v, reg_free, free_index=free)
    ds, dv = _dense(model, a, b, defects, ds0_fixed, reg_v, reg_free, free)
    np.testing.assert_allclose(step.ds, ds, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(step.dv, dv, rtol=1e-10, atol=1e-10)
    # the default free set (from N_FIXED on) with per-stage matrices, and a second back-substitution
    fac = factorize(model, a, b, N_FIXED, reg_v, reg_free)
    g_s, g_v = jnp.asarray(rng.normal(size=model.g_s.shape)), jnp.asarray(rng.normal(size=model.g_v.shape))
    step = back_substitute(fac, g_s, g_v, a, b, defects, ds0_fixed[:N_FIXED], N_FIXED)
    ds, dv = _dense(model._replace(g_s=g_s, g_v=g_v), a, b, defects, ds0_fixed[:N_FIXED], reg_v, reg_free)
    np.testing.assert_allclose(step.ds, ds, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(step.dv, dv, rtol=1e-10, atol=1e-10)
