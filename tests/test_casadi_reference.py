"""The benchmark's CasADi + Ipopt model (scripts/casadi_waiter.py) must be the same problem as
jaxwaiter's, or the solver comparison would compare two different problems: same torques and
cup wrenches, same normalised constraints, and the same optimum."""

import importlib.util

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from isolated import run_oracle

import jaxwaiter as jw
from jaxwaiter.dynamics.contact import contact_margins
from jaxwaiter.problem import constraint_layout, node_constraints, torques_and_wrenches
from jaxwaiter.solver.init import initial_guess

if importlib.util.find_spec("casadi") is None:
    pytest.skip("casadi is not installed", allow_module_level=True)


@pytest.mark.parametrize("name,model", [("paper", "coupled"), ("paper", "paper"), ("panda", "coupled")])
def test_casadi_node_and_stage_functions_equal_jax(name, model):
    """Under the named contact model (the benchmark solves the scenario's own, the default
    "coupled"); the coupled slip rows differ from the paper's, so a wrong model would show."""
    scen = jw.load_scenario(name).replace(N=20, contact_model=model)
    rng = np.random.default_rng(7)
    n, k = scen.robot.n_joints, scen.n_cups
    q, qd, qdd = rng.uniform(-1, 1, (5, n)), rng.uniform(-2, 2, (5, n)), rng.uniform(-6, 6, (5, n))
    te = rng.uniform(0.5, 3.0, (5, 1))
    s = np.concatenate([q, qd * te, qdd * te * te, te], axis=1)  # normalised node states
    # CasADi runs in its own process (tests/isolated.py says why)
    ref = run_oracle("casadi_node.py", scenario=name, contact_model=model, N=scen.N, q=q, qd=qd, qdd=qdd, s=s)
    r = scen.robot
    finite = [np.isfinite(np.asarray(lim)) for lim in (r.qd_max, r.qdd_max, r.tau_max)]
    for i in range(q.shape[0]):
        tau_j, w_j = torques_and_wrenches(scen, jnp.asarray(q[i]), jnp.asarray(qd[i]), jnp.asarray(qdd[i]))
        np.testing.assert_allclose(ref["tau"][i], np.asarray(tau_j), rtol=1e-12, atol=1e-10)
        np.testing.assert_allclose(ref["wrench"][i], np.asarray(w_j).ravel(), rtol=1e-12, atol=1e-12)
        # jaxwaiter's rows: q_max, q_min, then (x / x_max - 1, -x / x_max - 1) per group, then cups
        c = np.asarray(node_constraints(scen, jnp.asarray(s[i])))
        groups = [c[(2 + 2 * gi) * n : (3 + 2 * gi) * n][finite[gi]] + 1.0 for gi in range(3)]
        np.testing.assert_allclose(ref["g_rates"][i], np.concatenate(groups[:2]), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(ref["g_tau"][i], groups[2], rtol=1e-12, atol=1e-12)
        lay = constraint_layout(scen)  # per cup: lift, slip (two senses of the twist), tip, twist
        cups = np.concatenate([[c[lay.row(g, m)] for g, m in (("lift", nm), ("slip", nm), ("slip", f"{nm}/cw"), ("tip", nm), ("twist", nm))]
                               for nm in scen.cup_names])
        np.testing.assert_allclose(ref["g_cups"][i], cups, rtol=1e-10, atol=1e-12)
        # the model's other form of the slip and tip rows (norms, a benchmark baseline) against
        # jaxwaiter's margins: the larger slip row is the coupled slip margin (|M_z| exact there,
        # smoothed in the margin: within the eps), the tip row the tip margin
        m = contact_margins(w_j, scen.cups, slip_twist_coupling=scen.slip_twist_coupling)
        norms = ref["g_cups_norms"][i].reshape(k, 5)
        np.testing.assert_allclose(norms[:, [0, 4]], cups.reshape(k, 5)[:, [0, 4]], rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(np.max(norms[:, 1:3], axis=1), np.asarray(m.slip), rtol=0, atol=1e-5)
        np.testing.assert_allclose(norms[:, 3], np.asarray(m.tip), rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("slacks", [None, False])
def test_ipopt_optimum_equals_jaxwaiter(slacks):
    # the independent check of the solver: Ipopt on the CasADi model finds the same final time,
    # with the interior point's slack form (the default) and its strictly feasible form
    scen = jw.load_scenario("paper").replace(N=20)  # the default, coupled contact model
    sol = jw.solve(scen, options=jw.SolverOptions().with_ip(slacks=slacks))
    assert jw.Status(int(sol.status)) == jw.Status.CONVERGED
    g = jax.jit(initial_guess)(scen)
    s, v = np.asarray(g.s), np.asarray(g.v)
    ref = run_oracle("casadi_node.py", scenario="paper", contact_model=scen.contact_model, N=scen.N, q=s[:1, :6], qd=s[:1, :6], qdd=s[:1, :6], s=s[:1],
                     solve=1, s0=s, v0=v)
    assert bool(ref["success"]) and float(ref["max_violation"]) < 1e-6
    # each solver stops at its own tolerances: at N = 20 the optima differ by 1.1e-6 relative
    # (jaxwaiter's the shorter), at N = 150 by 1.3e-7 (scripts/bench_solve.py)
    assert abs(float(sol.t_e) - float(ref["t_e"])) <= 2e-6 * float(ref["t_e"])
