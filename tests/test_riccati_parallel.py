"""The parallel-in-time Riccati step (associative scans) against the sequential recursion and
one dense KKT solve of the same damped equality-constrained QP, on random stage-wise problems
(N = 1, odd and even N, fixed and free initial components, cross terms, defects, constant and
per-stage dynamics); and a whole interior-point solve with ``SolverOptions(riccati='parallel')``
against the default one."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxwaiter as jw
from jaxwaiter.scenario.scenario import scenario_from_dict
from jaxwaiter.solver import riccati, riccati_parallel
from jaxwaiter.solver.options import SolverOptions
from jaxwaiter.solver.riccati import QuadraticModel
from dense_kkt import dense_step
from test_studies import SPINNER_URDF

# (N, ns, nv, n_fixed, per-stage dynamics); STIFF below has the paper arm's size (ns = 3 n + 1)
CASES = [(1, 4, 2, 3, False), (2, 4, 2, 0, True), (7, 5, 2, 4, True), (12, 10, 3, 9, False)]


def _problem(seed, n_stages, ns, nv, n_fixed, per_stage, stiff=False):
    """A random problem; ``stiff``: the interior point's hard case, controls without curvature of
    their own (H_vv ~ 1e-14, damping 1e-13) and a terminal Hessian of 1e6, so that
    H_vv + diag(reg_v) is nearly singular while Q_vv is not."""
    rng = np.random.default_rng(seed)
    h = rng.normal(size=(n_stages + 1, ns + nv, ns + nv)) / np.sqrt(ns + nv)
    h = h @ np.swapaxes(h, 1, 2) + 0.5 * np.eye(ns + nv)  # stage Hessians, positive definite
    if stiff:
        h[:, ns:, :] *= 1e-7
        h[:, :, ns:] *= 1e-7
        h[-1] *= 1e6
    model = QuadraticModel(
        jnp.asarray(h[:, :ns, :ns]), jnp.asarray(h[:-1, :ns, ns:]), jnp.asarray(h[:-1, ns:, ns:]),
        jnp.asarray(rng.normal(size=(n_stages + 1, ns))), jnp.asarray(rng.normal(size=(n_stages, nv))),
    )
    shape = (n_stages,) if per_stage else ()
    a = np.eye(ns) + 0.3 / np.sqrt(ns) * rng.normal(size=shape + (ns, ns))
    b = rng.normal(size=shape + (ns, nv))
    defects = jnp.asarray(0.1 * rng.normal(size=(n_stages, ns)))
    ds0_fixed = jnp.asarray(rng.normal(size=n_fixed))
    reg_v, reg_free = jnp.asarray(rng.uniform(0.1, 1.0, nv)), jnp.asarray(rng.uniform(0.1, 1.0, ns - n_fixed))
    if stiff:
        reg_v = reg_v * 1e-13
    return model, jnp.asarray(a), jnp.asarray(b), defects, ds0_fixed, reg_v, reg_free


def _dense(model, a, b, defects, ds0_fixed, reg_v, reg_free):
    """The dense KKT reference; the first ``ds0_fixed.shape[0]`` initial components fixed."""
    return dense_step(model, a, b, defects, ds0_fixed, reg_v, reg_free, np.arange(ds0_fixed.shape[0], model.h_ss.shape[1]))


def _close(x, ref, rtol=1e-9):
    x, ref = np.asarray(x), np.asarray(ref)
    assert np.all(np.isfinite(x))
    err = np.max(np.abs(x - ref)) / max(np.max(np.abs(ref)), 1e-300)
    assert err <= rtol, f"relative difference {err:.2e} > {rtol:.0e}"


_solve_par = jax.jit(riccati_parallel.solve_step, static_argnums=5)
_solve_seq = jax.jit(riccati.solve_step, static_argnums=5)
_factor_par = jax.jit(riccati_parallel.factorize, static_argnums=3)
_factor_seq = jax.jit(riccati.factorize, static_argnums=3)


@pytest.mark.parametrize("case", CASES, ids=[f"N{c[0]}-ns{c[1]}-nv{c[2]}-fix{c[3]}-{'stage' if c[4] else 'const'}" for c in CASES])
def test_parallel_step_equals_sequential_and_dense(case):
    n_stages, ns, nv, n_fixed, per_stage = case
    model, a, b, defects, ds0_fixed, reg_v, reg_free = _problem(n_stages * 100 + ns, *case)
    step = _solve_par(model, a, b, defects, ds0_fixed, n_fixed, reg_v, reg_free)
    assert step.ds.shape == (n_stages + 1, ns) and step.dv.shape == (n_stages, nv)
    ds, dv = _dense(model, a, b, defects, ds0_fixed, reg_v, reg_free)
    _close(step.ds, ds)
    _close(step.dv, dv)
    if not per_stage:
        ref = _solve_seq(model, a, b, defects, ds0_fixed, n_fixed, reg_v, reg_free)
        _close(step.ds, ref.ds)
        _close(step.dv, ref.dv)
        fac, fac_ref = _factor_par(model, a, b, n_fixed, reg_v, reg_free), _factor_seq(model, a, b, n_fixed, reg_v, reg_free)
        for name in fac._fields:
            _close(getattr(fac, name), getattr(fac_ref, name))


def test_parallel_step_equals_sequential_with_per_stage_dynamics_and_free_components():
    """Per-stage A_k, B_k and a free component between fixed ones (t_e free, extra states after it
    fixed: the interior point with nonlinear stage dynamics): both sweeps give the same step."""
    n_stages, ns, nv = 9, 6, 2
    free = (3,)
    model, a, b, defects, _, reg_v, _ = _problem(77, n_stages, ns, nv, 3, True)
    ds0_fixed = jnp.asarray(np.random.default_rng(3).normal(size=ns - len(free)))
    reg_free = jnp.asarray([0.3])
    step = jax.jit(riccati_parallel.solve_step, static_argnums=(5, 8))(model, a, b, defects, ds0_fixed, 3, reg_v, reg_free, free)
    ref = jax.jit(riccati.solve_step, static_argnums=(5, 8))(model, a, b, defects, ds0_fixed, 3, reg_v, reg_free, free)
    _close(step.ds, ref.ds)
    _close(step.dv, ref.dv)
    fixed = [i for i in range(ns) if i not in free]
    _close(step.ds[0, np.asarray(fixed)], ds0_fixed)


STIFF = [(16, 4, 1, 3), (30, 19, 6, 18)]


@pytest.mark.parametrize("case", STIFF, ids=[f"N{c[0]}-ns{c[1]}-nv{c[2]}" for c in STIFF])
def test_parallel_step_with_nearly_singular_control_hessians(case):
    """Controls without curvature of their own: the plain scan loses every digit here (relative
    error of P 0.7-0.9, or NaN), the shifted one matches the sequential sweep."""
    model, a, b, defects, ds0_fixed, reg_v, reg_free = _problem(5, *case, False, stiff=True)
    step = _solve_par(model, a, b, defects, ds0_fixed, case[3], reg_v, reg_free)
    ref = _solve_seq(model, a, b, defects, ds0_fixed, case[3], reg_v, reg_free)
    _close(step.ds, ref.ds)
    _close(step.dv, ref.dv)
    ds, dv = _dense(model, a, b, defects, ds0_fixed, reg_v, reg_free)
    _close(step.ds, ds, rtol=1e-7)  # the dense solve itself is good to ~1e-10 here
    _close(step.dv, dv, rtol=1e-7)


def test_back_substitution_with_a_new_gradient_reuses_the_parallel_factorization():
    """The corrector's solve: the same Hessians, other gradients."""
    case = (9, 5, 2, 4, True)
    model, a, b, defects, ds0_fixed, reg_v, reg_free = _problem(3, *case)
    fac = _factor_par(model, a, b, case[3], reg_v, reg_free)
    rng = np.random.default_rng(4)
    g_s, g_v = jnp.asarray(rng.normal(size=model.g_s.shape)), jnp.asarray(rng.normal(size=model.g_v.shape))
    step = riccati_parallel.back_substitute(fac, g_s, g_v, a, b, defects, ds0_fixed, case[3])
    ds, dv = _dense(model._replace(g_s=g_s, g_v=g_v), a, b, defects, ds0_fixed, reg_v, reg_free)
    _close(step.ds, ds)
    _close(step.dv, dv)


def test_riccati_option_is_validated():
    with pytest.raises(ValueError, match=r"SolverOptions.riccati = 'fast' is invalid: one of 'sequential', 'parallel'"):
        SolverOptions(riccati="fast")


@pytest.fixture(scope="module")
def spinner(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("riccati_parallel")
    (tmp / "spinner.urdf").write_text(SPINNER_URDF)
    cup = {"position": [0.0, 0.0], "mass": 0.2, "footprint_radius": 0.03, "mu0": 0.4, "height": 0.05}
    return scenario_from_dict({"robot": {"file": str(tmp / "spinner.urdf"), "ee_link": "plate", "limits": {"qddd_max": [5000.0]}},
                               "tray": {"extent": [-0.3, 0.3, -0.3, 0.3]}, "cups": [cup], "start": {"q": [0.0]},
                               "goal": {"q": [1.5]}, "ocp": {"N": 16, "k": 0.0}}, base_dir=str(tmp))


def test_parallel_riccati_solve_equals_the_default_solve(spinner):
    ref = jw.solve(spinner, options=SolverOptions())
    par = jw.solve(spinner, options=SolverOptions(riccati="parallel"))
    assert int(ref.status) == int(jw.Status.CONVERGED) and int(par.status) == int(jw.Status.CONVERGED)
    assert int(par.inner_iterations) == int(ref.inner_iterations)
    assert abs(float(par.t_e) - float(ref.t_e)) <= 1e-8 * float(ref.t_e)
