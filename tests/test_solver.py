"""The time-optimal solver: problems with known answers, failure statuses, KKT by autodiff
against finite differences, warm start, no recompilation for new numbers."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxwaiter as jw
from jaxwaiter.scenario.scenario import scenario_from_dict
from jaxwaiter.solver.types import Multipliers
from jaxwaiter.solver.kkt import constraints, lagrangian
from jaxwaiter.solver.init import initial_guess
from jaxwaiter.solver.reason import iteration_cap_reason
from jaxwaiter.solver.integrator import rollout
from jaxwaiter.problem import start_state

G = 9.81
SPINNER = """<robot name="spinner">
  <link name="base"/>
  <link name="arm"><inertial><origin xyz="0.1 0 0"/><mass value="1.0"/>
    <inertia ixx="0.001" iyy="0.001" izz="0.001" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="plate"/>
  <joint name="yaw" type="revolute"><parent link="base"/><child link="arm"/><axis xyz="0 0 1"/>
    <limit lower="-6" upper="6" effort="1000" velocity="{vel}"/></joint>
  <joint name="plate_fixed" type="fixed"><parent link="arm"/><child link="plate"/><origin xyz="{radius} 0 0.05"/></joint>
</robot>
"""


def _spinner(tmp_path, *, radius=0.0, vel=2.0, jerk=40.0, acc=None, cups=(), q_goal=2.0, N=40, k=0.0):
    p = tmp_path / "spinner.urdf"
    p.write_text(SPINNER.format(vel=vel, radius=radius))
    limits = {"qddd_max": [jerk]}
    if acc is not None:
        limits["qdd_max"] = [acc]
    d = {
        "robot": {"file": str(p), "ee_link": "plate", "limits": limits},
        "tray": {"extent": [-0.3, 0.3, -0.3, 0.3]},
        "cups": list(cups),
        "start": {"q": [0.0]},
        "goal": {"q": [q_goal]},
        "ocp": {"N": N, "k": k},
    }
    return scenario_from_dict(d, base_dir=str(tmp_path))


def test_one_joint_jerk_and_speed_limits_match_the_closed_form(tmp_path):
    """Rest to rest over D with |qd| <= V, |u| <= J only: t* = D/V + 2 sqrt(V/J) when V is
    reached (D >= 2 V sqrt(V/J)), else 4 (D / (2J))^(1/3)."""
    D, V, J = 2.0, 2.0, 40.0
    scen = _spinner(tmp_path, vel=V, jerk=J, q_goal=D, N=48)
    sol = jw.solve(scen)
    t1 = np.sqrt(V / J)
    assert D >= 2 * V * t1
    t_star = D / V + 2 * t1
    assert sol.status in (jw.Status.CONVERGED, jw.Status.ACCEPTABLE), sol.message
    assert float(sol.max_violation) <= 1e-6
    assert abs(float(sol.t_e) / t_star - 1.0) <= 0.02, (float(sol.t_e), t_star)
    # the speed limit is active in the cruise phase, the jerk limit in the transitions
    act = sol.active_fractions(tol=1e-3)
    assert act["qd_pos"] > 0.2 and act["jerk"] > 0.2


def test_short_move_without_cruise_matches_pure_jerk_profile(tmp_path):
    D, V, J = 0.2, 5.0, 40.0
    scen = _spinner(tmp_path, vel=V, jerk=J, q_goal=D, N=48)  # the structure of the test above: one compile
    sol = jw.solve(scen)
    t_star = 4.0 * (D / (2 * J)) ** (1.0 / 3.0)
    assert np.max(np.abs(np.asarray(sol.qd))) < V
    assert abs(float(sol.t_e) / t_star - 1.0) <= 0.02, (float(sol.t_e), t_star)


def test_friction_limited_rotation_respects_the_hand_derived_bound(tmp_path):
    """A cup at radius R on a turntable: |f_t| = m R sqrt(omega^4 + alpha^2) <= mu0 m g, so
    |alpha| <= A and omega^2 <= A with A = mu0 g / R: t_e >= max(2 sqrt(Theta / A), Theta / sqrt(A))."""
    R, mu0, theta = 0.25, 0.3, 2.0
    cup = {"position": [0.0, 0.0], "mass": 0.2, "footprint_radius": 0.03, "mu0": mu0, "height": 0.05}
    scen = _spinner(tmp_path, radius=R, vel=50.0, jerk=5000.0, cups=[cup], q_goal=theta, N=40)
    sol = jw.solve(scen)
    A = mu0 * G / R
    bound = max(2 * np.sqrt(theta / A), theta / np.sqrt(A))
    assert sol.status in (jw.Status.CONVERGED, jw.Status.ACCEPTABLE), sol.message
    assert float(sol.t_e) >= bound * (1 - 1e-3)
    assert float(sol.t_e) <= 1.35 * bound
    w = np.asarray(sol.wrench)[:, 0]
    ft = np.hypot(w[:, 0], w[:, 1])
    np.testing.assert_allclose(w[:, 2], 0.2 * G, rtol=1e-9)  # level turntable: f_z = m g
    assert np.all(ft <= mu0 * w[:, 2] * (1 + 1e-5))
    assert sol.active_fractions(tol=1e-3)["slip"] > 0.5  # friction decides the motion


def test_a_cup_that_slips_at_rest_is_infeasible_with_a_reason(tmp_path):
    p = tmp_path / "spinner.urdf"
    p.write_text(SPINNER.format(vel=2.0, radius=0.1).replace('<origin xyz="0.1 0 0.05"/>', '<origin xyz="0.1 0 0.05" rpy="0.5 0 0"/>'))
    d = {
        "robot": {"file": str(p), "ee_link": "plate", "limits": {"qddd_max": [40.0]}},
        "cups": [{"position": [0.0, 0.0], "mass": 0.2, "footprint_radius": 0.03, "mu0": 0.3, "height": 0.05}],
        "start": {"q": [0.0]},
        "goal": {"q": [1.0]},
        "ocp": {"N": 20, "k": 0.0},
    }
    with pytest.raises(jw.ScenarioError, match="slip"):
        scenario_from_dict(d, base_dir=str(tmp_path))
    scen = scenario_from_dict(d, base_dir=str(tmp_path), check_static=False)
    sol = jw.solve(scen)
    assert int(sol.status) == jw.Status.INFEASIBLE and not sol.success
    assert "rest" in sol.message and "slip" in sol.message


@pytest.mark.parametrize("method", ["ip", "al"])
def test_iteration_cap_reports_max_iterations_not_success(tmp_path, method):
    scen = _spinner(tmp_path, q_goal=2.0, N=48)
    opts = jw.SolverOptions(method=method).with_al(max_outer=1, polish_steps=0).with_ip(max_iterations=2)
    sol = jw.solve(scen, options=opts)
    assert int(sol.status) == jw.Status.MAX_ITERATIONS and not sol.success
    assert int(sol.outer_iterations) <= 2
    if method == "ip":
        # the reason tells a stop at the cap from a stop before it (no acceptable step)
        assert int(sol.outer_iterations) == 2 and sol.reason.startswith("limit 2 interior-point iterations; last iterate")
        post = {f: getattr(sol, f) for f in ("max_violation", "stationarity", "complementarity", "node_margins",
                                             "jerk_margins", "terminal_residual")}
        stuck = iteration_cap_reason(post, sol.constraint_names, sol.joint_names, opts, iterations=1)
        assert stuck.startswith("stopped after 1 of at most 2 interior-point iterations: no step was accepted"), stuck
        assert stuck.split("; ", 1)[1] == sol.reason.split("; ", 1)[1]


def test_an_inexact_newton_solve_that_stops_short_is_retried_with_the_exact_step():
    """With the Newton-Euler curvature at half of the nodes (the default), a solve that stops
    without converging runs again with it at every node (``ip.exact_retry``): here both stop at
    a cap of 2 iterations, the reason says so and the first attempt's state is kept; without the
    retry the reason is the cap's alone."""
    scen = jw.load_scenario("paper").replace(N=8)
    opts = jw.SolverOptions().with_ip(max_iterations=2)
    sol = jw.solve(scen, options=opts)
    assert int(sol.status) == jw.Status.MAX_ITERATIONS and int(sol.outer_iterations) == 2
    assert sol.reason.startswith("limit 2 interior-point iterations; last iterate"), sol.reason
    assert sol.reason.endswith("the first attempt, with the Newton-Euler curvature at part of the nodes (ip.hessian_nodes), "
                               "stopped after 2 iterations without converging; a second attempt with the curvature at "
                               "every node did not converge either (its last iterate is reported)"), sol.reason
    plain = jw.solve(scen, options=opts.with_ip(exact_retry=False))
    assert "second attempt" not in plain.reason and plain.reason.startswith("limit 2 interior-point iterations")
    np.testing.assert_allclose(plain.t_e, sol.t_e, rtol=1e-12)  # the first attempt's state


def test_active_set_polish_reaches_the_kkt_point_of_the_augmented_lagrangian_iterate(tmp_path):
    cup = {"position": [0.0, 0.0], "mass": 0.2, "footprint_radius": 0.03, "mu0": 0.4, "height": 0.05}
    scen = _spinner(tmp_path, radius=0.2, vel=50.0, jerk=5000.0, cups=[cup], q_goal=1.5, N=24)
    raw = jw.solve(scen, options=jw.SolverOptions(method="al").with_al(polish_steps=0, max_outer=6))
    pol = jw.solve(scen, options=jw.SolverOptions(method="al").with_al(max_outer=6))
    assert int(pol.status) == jw.Status.CONVERGED, pol.message
    assert float(pol.kkt) <= min(1e-9, 0.1 * float(raw.kkt)) and float(pol.max_violation) <= 1e-9
    assert float(pol.t_e) <= float(raw.t_e) * (1 + 1e-6)  # raw may sit 1e-7 outside the constraints
    # and it is the optimum the full augmented-Lagrangian run approaches
    full = jw.solve(scen, options=jw.SolverOptions(method="al").with_al(polish_steps=0, max_outer=80, stall_rtol=1e-12))
    assert float(pol.t_e) == pytest.approx(float(full.t_e), rel=1e-5)
    # and the interior-point method (the default) finds the same optimum
    ipm = jw.solve(scen)
    assert int(ipm.status) == jw.Status.CONVERGED, ipm.message
    assert float(ipm.t_e) == pytest.approx(float(pol.t_e), rel=1e-6)


def test_kkt_gradient_matches_central_differences_of_the_lagrangian(tmp_path):
    cup = {"position": [0.02, -0.01], "mass": 0.2, "footprint_radius": 0.03, "mu0": 0.5, "height": 0.05}
    scen = _spinner(tmp_path, radius=0.2, cups=[cup], q_goal=1.0, N=12, k=1e-3)
    g = initial_guess(scen)
    rng = np.random.default_rng(3)
    v = g.v + 0.1 * jnp.asarray(rng.normal(size=g.v.shape)) * jnp.max(jnp.abs(g.v))
    te = g.s[0, -1] * 0.8
    c = constraints(scen, rollout(start_state(scen), te, v, scen.N), v)
    lam = Multipliers(
        jnp.asarray(rng.uniform(0, 1, c.node.shape)), jnp.asarray(rng.uniform(0, 1, c.interval.shape)), jnp.asarray(rng.normal(size=c.terminal.shape))
    )

    def lag(z):
        return lagrangian(scen, rollout(start_state(scen), z[-1], z[:-1].reshape(v.shape), scen.N), z[:-1].reshape(v.shape), lam)

    z0 = jnp.concatenate([v.ravel(), te[None]])
    grad = np.asarray(jax.grad(lag)(z0))
    h = 1e-6 * np.maximum(1.0, np.abs(np.asarray(z0)))
    fd = np.array([(float(lag(z0.at[i].add(h[i]))) - float(lag(z0.at[i].add(-h[i])))) / (2 * h[i]) for i in range(z0.size)])
    np.testing.assert_allclose(grad, fd, rtol=1e-5, atol=1e-7 * np.max(np.abs(fd)))


def test_warm_start_and_no_recompilation_for_new_numbers(tmp_path):
    cup = {"position": [0.0, 0.0], "mass": 0.2, "footprint_radius": 0.03, "mu0": 0.4, "height": 0.05}
    scen = _spinner(tmp_path, radius=0.2, vel=50.0, jerk=5000.0, cups=[cup], q_goal=1.5, N=40)  # as the friction test
    first = jw.solve(scen)
    # same structure, other numbers: the compiled solver is reused
    from dataclasses import replace

    scen2 = scen.replace(cups=replace(scen.cups, mu0=scen.cups.mu0 * 1.2))
    second = jw.solve(scen2)
    assert second.compile_time == 0.0
    assert float(second.t_e) < float(first.t_e)  # more friction, faster
    warm = jw.solve(scen2, init=second)
    assert int(warm.inner_iterations) < int(second.inner_iterations)
    assert abs(float(warm.t_e) - float(second.t_e)) <= 1e-4 * float(second.t_e)


def test_warm_start_from_a_neighbour_that_cannot_start_the_interior_point_falls_back():
    """Paper scenario, N = 30: the optimum at mu0 = 0.5 slips at mu0 = 0.49 and slowing it down
    makes slip worse (the tray is tilted against the inertia), so the interior point cannot
    start there. The solve must not report INFEASIBLE: it starts from the default guess, says
    so, and finds the cold optimum. From its own optimum the warm start takes fewer steps."""
    from jaxwaiter.studies.params import with_params

    scen = jw.load_scenario("paper").replace(N=30)
    sol = jw.solve(scen)
    assert sol.status == jw.Status.CONVERGED, sol.message
    own = jw.solve(scen, init=sol)
    assert own.status == jw.Status.CONVERGED and "default initial guess" not in own.message
    assert int(own.inner_iterations) < int(sol.inner_iterations) // 2
    assert abs(float(own.t_e) - float(sol.t_e)) <= 1e-6 * float(sol.t_e)
    tighter = with_params(scen, {"mu0": 0.49})
    cold = jw.solve(tighter)
    warm = jw.solve(tighter, init=sol)
    assert warm.status == jw.Status.CONVERGED, warm.message
    assert "default initial guess" in warm.message
    assert abs(float(warm.t_e) - float(cold.t_e)) <= 1e-7 * float(cold.t_e)
    assert float(warm.t_e) > float(sol.t_e)  # less friction, slower


def test_path_following_equals_point_to_point_for_one_joint(tmp_path):
    """With one joint the straight line is the only path: both formulations agree."""

    cup = {"position": [0.0, 0.0], "mass": 0.2, "footprint_radius": 0.03, "mu0": 0.4, "height": 0.05}
    scen = _spinner(tmp_path, radius=0.2, vel=50.0, jerk=5000.0, cups=[cup], q_goal=1.5, N=40)  # as the friction test
    ptp = jw.solve(scen)
    pf = jw.solve(scen.replace(path_following=True))
    assert pf.status in (jw.Status.CONVERGED, jw.Status.ACCEPTABLE), pf.message
    assert np.shape(pf.s) == (41, 4) and np.shape(pf.q) == (41, 1)
    assert abs(float(pf.t_e) - float(ptp.t_e)) <= 1e-3 * float(ptp.t_e)
    np.testing.assert_allclose(pf.q[-1], [1.5], atol=1e-6)


def test_paper_point_to_point_beats_path_following_and_both_are_feasible():
    """The paper's comparison at reduced size (N = 30): the PtP optimum is no slower than the
    time-optimal motion along the straight joint-space line, and friction is active."""

    scen = jw.load_scenario("paper").replace(N=30)
    ptp = jw.solve(scen)
    pf = jw.solve(scen.replace(path_following=True))
    for sol in (ptp, pf):
        assert sol.status in (jw.Status.CONVERGED, jw.Status.ACCEPTABLE), sol.message
        assert float(sol.max_violation) <= 1e-6
        np.testing.assert_allclose(sol.q[0], scen.q0, atol=1e-9)
        np.testing.assert_allclose(sol.q[-1], scen.qe, atol=1e-5)
    assert float(ptp.t_e) <= float(pf.t_e) * (1 + 1e-6)
    assert pf.active_fractions(tol=1e-3)["slip"] > 0.5
    # path following keeps the joints on the line: q - q0 is parallel to qe - q0
    dq = np.asarray(scen.qe - scen.q0)
    rel = (np.asarray(pf.q) - np.asarray(scen.q0)) / dq[0]
    np.testing.assert_allclose(rel[:, 1:], 0.0, atol=1e-12)
