"""Studies: sweeps (vmap, chunks, resume, sharding), sensitivities of the optimum, layout design.

One problem structure (paper, N = 30) for all of them, so that the compiled programs are shared:
the vmapped chunk solver (batch 2), the forward-mode sensitivity, the gradient of the design.
"""

import dataclasses
import json
import os
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxwaiter as jw
from jaxwaiter.dynamics.kinematics import tray_pose
from jaxwaiter.errors import ScenarioError
from jaxwaiter.studies.design import LayoutOptions, design_layout, layout_feasible, project_layout
from jaxwaiter.studies.params import get_params, with_params
from jaxwaiter.studies.sensitivities import optimal_time_gradient
from jaxwaiter.studies.sweep import make_cases, sweep
from test_solver import SPINNER

N = 30
OK = (int(jw.Status.CONVERGED), int(jw.Status.ACCEPTABLE))
# every sweep in this file uses these three zipped axes and chunks of 2: one compiled program
AXES = ("mu0", "x.cup1", "tau_max_scale")


@pytest.fixture(scope="module")
def scen():
    """The paper scenario at N = 30 under the paper's contact model (separate slip and twist
    conditions; the figures quoted below were measured with it). Sweeps and sensitivities do not
    depend on the model; the design check below takes the default, coupled one."""
    sc = jw.load_scenario("paper").replace(N=N, contact_model="paper")
    assert sc.contact_model == "paper"
    return sc


def _zipped(scen, **vals):
    base = {"mu0": float(scen.cups.mu0[0]), "x.cup1": float(scen.cups.position[0, 0]), "tau_max_scale": 1.0}
    n = max(len(v) for v in vals.values())
    return {k: np.asarray(vals.get(k, [base[k]] * n), dtype=float) for k in AXES}


def test_with_params_sets_named_numbers_and_rejects_unknown_names(scen):
    s2 = with_params(scen, {"mu0.cup2": 0.3, "position.cup1": [0.1, 0.02], "mass": 0.2, "qd_max_scale": 0.5})
    np.testing.assert_allclose(np.asarray(s2.cups.mu0), [0.5, 0.3])
    np.testing.assert_allclose(np.asarray(s2.cups.position[0]), [0.1, 0.02])
    np.testing.assert_allclose(np.asarray(s2.cups.mass), [0.2, 0.2])
    # the inertia scales with the mass (same shape, denser)
    np.testing.assert_allclose(np.asarray(s2.cups.inertia), np.asarray(scen.cups.inertia) * 0.2 / 0.12)
    np.testing.assert_allclose(np.asarray(s2.robot.qd_max), 0.5 * np.asarray(scen.robot.qd_max))
    assert float(get_params(s2, ["y.cup1"])["y.cup1"]) == pytest.approx(0.02)
    with pytest.raises(ScenarioError, match=r"mu1.*mu0"):
        with_params(scen, {"mu1": 0.3})
    with pytest.raises(ScenarioError, match="position.cup1"):
        with_params(scen, {"position.cup1": 0.3})
    with pytest.raises(ScenarioError, match="x.cup1"):
        make_cases({"x.cup1": [[0.1, 0.2]]})


@pytest.fixture(scope="module")
def friction_sweep(scen, tmp_path_factory):
    """mu0 = 0.3 ... 0.8 and one case whose torque limits are below the static load."""
    out = tmp_path_factory.mktemp("sweep")
    cases = _zipped(scen, mu0=[0.3, 0.4, 0.5, 0.6, 0.8, 0.5], tau_max_scale=[1, 1, 1, 1, 1, 0.01])
    res = sweep(scen, cases, product=False, out=str(out), chunk_size=2, progress=False)
    return out, cases, res


def test_sweep_rows_equal_single_solves_and_mark_failed_cases(scen, friction_sweep):
    out, cases, res = friction_sweep
    assert res.n_cases == 6
    rows = [json.loads(x) for x in (out / "rows.jsonl").read_text().splitlines()]
    assert sorted(r["case"] for r in rows) == list(range(6))
    # the case with 1 % of the torque limits cannot even hold the cups still: marked, not NaN,
    # and it did not spoil the other case of its chunk
    assert res.rows[5]["status"] == "infeasible" and res.status[5] == int(jw.Status.INFEASIBLE)
    assert np.all(np.isin(res.status[:5], OK))
    assert np.all(res.max_violation[:5] <= 1e-6)
    for i in (1, 4):
        single = jw.solve(with_params(scen, {k: cases[k][i] for k in AXES}))
        assert int(single.status) in OK
        assert res.t_e[i] == pytest.approx(float(single.t_e), rel=1e-6)


def test_sweep_physics_te_non_increasing_in_friction(friction_sweep):
    _, _, res = friction_sweep
    t = res.t_e[:5]
    # more friction never makes the optimum slower (up to the solver's accuracy)
    assert np.all(np.diff(t) <= 2e-5 * t[:-1]), t
    # at low friction the cups limit the motion
    assert res.active[0] == "slip"
    assert t[0] > t[2] * 1.05


def test_sweep_resumes_from_disk_and_loses_at_most_a_chunk(scen, friction_sweep):
    out, cases, res = friction_sweep
    rows_path = out / "rows.jsonl"
    lines = rows_path.read_text().splitlines()
    # an interruption in the middle of writing chunk 2: its rows are lost, one is cut off
    rows_path.write_text("\n".join(lines[:4]) + "\n" + lines[4][:10])
    res2 = sweep(scen, cases, product=False, out=str(out), chunk_size=2, progress=False)
    np.testing.assert_allclose(res2.t_e[:5], res.t_e[:5], rtol=1e-12)
    assert list(res2.status) == list(res.status)
    # a different sweep into the same directory is refused
    with pytest.raises(ScenarioError, match="out"):
        sweep(scen, _zipped(scen, mu0=[0.3, 0.9]), product=False, out=str(out), chunk_size=2, progress=False)


def test_moving_a_cup_toward_the_rotation_axis_does_not_slow_the_motion(scen):
    # q0 and qe differ in joint 1 only, so the path-following problem is a pure base rotation:
    # every inertial load on a cup grows with its distance from the base axis
    pf = scen.replace(path_following=True)
    tr = tray_pose(scen.robot, scen.q0)
    to_axis_world = -np.array([float(tr.pos[0]), float(tr.pos[1]), 0.0])
    to_axis_tray = np.asarray(tr.rot).T @ (to_axis_world / np.linalg.norm(to_axis_world))
    assert abs(to_axis_tray[0]) > 0.9  # on this tray, x points toward / away from the axis
    x0 = float(scen.cups.position[0, 0])
    step = 0.04 * np.sign(to_axis_tray[0])
    t = []
    for x in (x0 - step, x0, x0 + step, x0 + 2 * step):
        both = with_params(pf, {"x.cup1": x, "x.cup2": x})
        sol = jw.solve(both)
        assert int(sol.status) in OK
        t.append(float(sol.t_e))
    assert np.all(np.diff(t) <= 2e-5 * np.asarray(t[:-1])), t
    assert t[0] > t[-1] * 1.01, t  # 12 cm nearer the axis is clearly faster


@jw.jit
def _tangent(sc, d):
    """Forward mode through the optimality conditions: (t_e, q) and their derivatives along d.
    ``jw.solve`` on traced numbers takes the pure path."""

    def f(s):
        sol = jw.solve(s)
        return sol.t_e, sol.q

    return jax.jvp(f, (sc,), (d,))


def _direction(scen, **fields):
    d = jax.tree_util.tree_map(jnp.zeros_like, scen)
    return d.replace(cups=dataclasses.replace(d.cups, **fields))


def _fd_base(scen, name, center, h, offsets=(-3, -1, 1, 3)):
    """Central differences of re-solved optima around center + 2 k h, at the first base point
    whose two neighbours both converged (KKT <= 1e-6): a solve that stops 'acceptable' can sit
    a few 1e-4 (relative) above the optimum, which a difference over 2 h would amplify."""
    vals = [center + o * h for o in offsets]
    res = sweep(scen, _zipped(scen, **{name: vals}), product=False, chunk_size=2, progress=False)
    for i in range(len(vals) - 1):
        if res.status[i] == res.status[i + 1] == int(jw.Status.CONVERGED):
            return 0.5 * (vals[i] + vals[i + 1]), (res.t_e[i + 1] - res.t_e[i]) / (vals[i + 1] - vals[i])
    pytest.fail(f"no two neighbouring solves converged around {name} = {center}: {res.status}")


def test_sensitivities_match_finite_differences_of_resolved_optima(scen):
    mu, x = float(scen.cups.mu0[0]), float(scen.cups.position[0, 0])
    h_mu, h_x = 0.01, 0.004
    base_mu, fd_mu = _fd_base(scen, "mu0", mu, h_mu)
    base_x, fd_x = _fd_base(scen, "x.cup1", x, h_x)
    # forward mode through the optimality conditions at the same base points
    sc_mu = with_params(scen, {"mu0": base_mu})
    _, (dt_mu, dq_mu) = _tangent(sc_mu, _direction(sc_mu, mu0=jnp.ones_like(scen.cups.mu0)))
    sc_x = with_params(scen, {"x.cup1": base_x})
    _, (dt_x, _) = _tangent(sc_x, _direction(sc_x, position=jnp.zeros_like(scen.cups.position).at[0, 0].set(1.0)))
    assert float(dt_mu) < 0  # more friction, faster
    assert float(dt_mu) == pytest.approx(fd_mu, rel=0.02)
    assert float(dt_x) == pytest.approx(fd_x, rel=0.02, abs=0.02 * abs(fd_mu) * h_mu / h_x)

    # the whole trajectory: d q / d mu0 against re-solved trajectories (q at the nodes, which sit
    # at fixed fractions of t_e)
    q_lo = jw.solve(with_params(scen, {"mu0": base_mu - h_mu})).q
    q_hi = jw.solve(with_params(scen, {"mu0": base_mu + h_mu})).q
    fd_q = (np.asarray(q_hi) - np.asarray(q_lo)) / (2 * h_mu)
    err = np.linalg.norm(np.asarray(dq_mu) - fd_q) / np.linalg.norm(fd_q)
    assert err < 0.05, err


def test_reverse_mode_gradient_equals_forward_mode(scen):
    sol, g = optimal_time_gradient(scen)  # reverse mode (linearise and transpose the KKT rule)
    assert int(sol.status) in OK
    for field, d in (("mu0", jnp.ones_like(scen.cups.mu0)), ("position", jnp.zeros_like(scen.cups.position).at[1, 1].set(1.0))):
        _, (dt, _) = _tangent(scen, _direction(scen, **{field: d}))
        assert float(jnp.sum(getattr(g.cups, field) * d)) == pytest.approx(float(dt), rel=1e-6, abs=1e-9)
    # envelope theorem: d J* / d mu0 = d L / d mu0 at fixed (z*, lambda*), against central
    # differences of re-solved optima. J* is the objective, t_e* plus the jerk regulariser
    # (k / N) sum |v|^2 / t_e^5, which is 2.3 % of J* here and has its own slope: d J* / d mu0
    # = -0.679 while d t_e* / d mu0 = -0.632 (measured), so the envelope is compared with J*.
    from jaxwaiter.problem import objective
    from jaxwaiter.solver.kkt import lagrangian

    def lag(mu):
        sc = with_params(scen, {"mu0": mu})
        return lagrangian(sc, sol.s, sol.v, sol.multipliers)

    def j_star(mu):
        sc = with_params(scen, {"mu0": mu})
        s_ = jw.solve(sc)
        assert int(s_.status) in OK
        return float(objective(sc, s_.s, s_.v))

    h = 0.01
    fd_j = (j_star(0.5 + h) - j_star(0.5 - h)) / (2 * h)
    assert float(jax.grad(lag)(0.5)) == pytest.approx(fd_j, rel=1e-3)
    assert abs(fd_j - float(jnp.sum(g.cups.mu0))) > 0.03 * abs(fd_j)  # J* and t_e* slopes do differ

    # warm-started from this optimum, a scenario with less friction (where the interior point
    # cannot start from it: it slips, slowed down too) falls back to the default start and
    # gives the cold solve's optimum and gradient, not INFEASIBLE
    tighter = with_params(scen, {"mu0": 0.49})
    sol_c, g_c = optimal_time_gradient(tighter)
    sol_w, g_w = optimal_time_gradient(tighter, init=sol)
    assert int(sol_w.status) in OK, sol_w.message
    assert float(sol_w.t_e) == pytest.approx(float(sol_c.t_e), rel=1e-9)
    np.testing.assert_allclose(np.asarray(g_w.cups.mu0), np.asarray(g_c.cups.mu0), rtol=1e-6)


def test_layout_design_is_faster_admissible_and_holds_its_cups_in_mujoco(scen):
    """The design check, with the default contact model ("coupled", under which the paper's
    optimum holds its cups in MuJoCo at mu0: test_verification): the designed
    layout is inside the tray, its cups keep their distance, it is faster than the paper's
    layout, and its optimum, replayed in C MuJoCo with free cups at mu_sim = mu0, neither slips
    more than 1 mm, tilts more than 1 deg nor lifts (the thresholds of the verification tests)."""
    from jaxwaiter.verification.api import verify
    from jaxwaiter.verification.sweep import Sweep

    coupled = scen.replace(contact_model="coupled")  # the default model; a traced number: same programs
    assert coupled.contact_model == jw.load_scenario("paper").contact_model == "coupled"
    opts = LayoutOptions(steps=4, learning_rate=0.01)
    res = design_layout(coupled, options=opts)
    r0 = float(np.max(np.asarray(scen.cups.footprint_radius)))
    ext = np.asarray(scen.tray_extent)
    lo = np.array([[ext[0] + r0, ext[2] + r0]] * 2)
    hi = np.array([[ext[1] - r0, ext[3] - r0]] * 2)
    assert layout_feasible(res.positions, lo, hi, 2 * r0 + opts.clearance)
    assert res.t_e < res.t_e_before * (1 - 1e-3)
    # the designed layout re-solved from scratch gives the reported time (to 5e-4: a solve that
    # stops 'acceptable' can sit a few 1e-4 above the optimum; measured 1.4e-4 once, without
    # the coupling)
    again = jw.solve(res.scenario)
    assert int(again.status) in OK
    assert float(again.t_e) == pytest.approx(res.t_e, rel=5e-4)
    mu0 = float(scen.cups.mu0[0])
    v = verify(res.scenario, again, sweep=Sweep(mu=(mu0,)))
    assert np.all(v.slip_mm[0] < 1.0) and np.all(v.tilt_deg[0] < 1.0) and np.all(v.lift_mm[0] < 0.1), (v.slip_mm, v.tilt_deg, v.lift_mm)
    assert not np.any(v.fallen[0])


def test_projection_onto_admissible_layouts():
    lo, hi = np.array([[0.0, 0.0]] * 2), np.array([[1.0, 1.0]] * 2)
    p = project_layout(np.array([[0.5, 0.5], [0.52, 0.5]]), lo, hi, 0.2)
    assert layout_feasible(p, lo, hi, 0.2)
    np.testing.assert_allclose(p.mean(axis=0), [0.51, 0.5], atol=1e-12)  # symmetric push
    p = project_layout(np.array([[-1.0, 2.0], [0.5, 0.5]]), lo, hi, 0.2)
    np.testing.assert_allclose(p[0], [0.0, 1.0])


SHARDED = r"""
import json, os, sys
import numpy as np
import jax
from jaxwaiter.scenario.scenario import scenario_from_dict
from jaxwaiter.studies.sweep import sweep
assert len(jax.devices()) == 4, jax.devices()
tmp = sys.argv[1]
with open(os.path.join(tmp, "spinner.urdf"), "w") as fh:
    fh.write(sys.argv[2])
cup = {"position": [0.0, 0.0], "mass": 0.2, "footprint_radius": 0.03, "mu0": 0.4, "height": 0.05}
scen = scenario_from_dict({"robot": {"file": os.path.join(tmp, "spinner.urdf"), "ee_link": "plate", "limits": {"qddd_max": [5000.0]}},
                           "tray": {"extent": [-0.3, 0.3, -0.3, 0.3]}, "cups": [cup], "start": {"q": [0.0]}, "goal": {"q": [1.5]},
                           "ocp": {"N": 16, "k": 0.0}}, base_dir=tmp)
mus = np.linspace(0.3, 0.6, 8)
one = sweep(scen, mu0=mus, chunk_size=4, devices=jax.devices()[:1], progress=False)
four = sweep(scen, mu0=mus, chunk_size=4, progress=False)  # 4 cases a chunk, one per device
print(json.dumps({"one": one.t_e.tolist(), "four": four.t_e.tolist(), "s1": one.status.tolist(), "s4": four.status.tolist()}))
"""

# the one-joint test arm of the solver tests (its speed limit raised, plate 0.2 m out)
SPINNER_URDF = SPINNER.format(vel=50.0, radius=0.2)


def test_sweep_shards_over_four_host_devices(tmp_path):
    """A small one-joint problem (cheap to compile): the same sweep on one and on four host
    devices, in one process with four devices."""
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=4")
    out = subprocess.run([sys.executable, "-c", SHARDED, str(tmp_path), SPINNER_URDF], capture_output=True, text=True, env=env,
                         timeout=1500, check=False)
    assert out.returncode == 0, out.stderr[-3000:]
    got = json.loads(out.stdout.strip().splitlines()[-1])
    assert all(s in OK for s in got["s1"]) and got["s4"] == got["s1"]
    np.testing.assert_allclose(got["four"], got["one"], rtol=1e-9)
    assert np.all(np.diff(got["one"]) <= 1e-9)  # more friction, never slower


def test_cli_sweep_writes_rows_table_summary_and_figure(tmp_path, friction_sweep):
    out = tmp_path / "sw"
    cmd = [sys.executable, "-m", "jaxwaiter.cli", "sweep", "paper", "--N", str(N), "--mu0", "0.4,0.6", "--chunk-size", "2", "--out", str(out),
           "--contact-model", "paper"]  # the model of the in-process sweep it is compared with
    env = dict(os.environ, JAXWAITER_PROGRESS="on")  # progress lines also into a pipe
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=1500, check=False, env=env)
    assert res.returncode == 0, res.stdout + res.stderr[-3000:]
    assert "2/2 cases" in res.stdout and "cases/s" in res.stdout  # the progress counter
    rows = [json.loads(x) for x in (out / "rows.jsonl").read_text().splitlines()]
    assert [r["mu0"] for r in rows] == [0.4, 0.6]
    _, _, ref = friction_sweep  # the same cases solved in this process (mu0 0.4 and 0.6)
    assert rows[0]["t_e"] == pytest.approx(ref.t_e[1], rel=1e-6) and rows[1]["t_e"] == pytest.approx(ref.t_e[3], rel=1e-6)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["n_ok"] == 2 and summary["contact_model"] == "paper"
    assert (out / "t_e_vs_mu0.png").stat().st_size > 10_000
    assert "t_e [s]" in (out / "table.txt").read_text()
