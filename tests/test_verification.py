"""Physics verification in MuJoCo: closed-form calibration of the contact model,
the paper optimum replayed with free cups, model-vs-MuJoCo contact wrenches, CPU vs MJX.

Every run is C MuJoCo on the CPU except the MJX agreement check (MJX on the CPU, tiny batch).
"""

from types import SimpleNamespace

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxwaiter._config import G_REF
from jaxwaiter.dynamics.contact import contact_margins, contact_wrenches_tray
from jaxwaiter.scenario.scenario import load_scenario, scenario_from_dict
from jaxwaiter.verification.api import verify
from jaxwaiter.verification.replay import reference
from jaxwaiter.verification.sweep import Sweep, parse_sweep

SLIDE = """<mujoco model="slide_tray">
  <custom>
    <numeric name="jaxwaiter_qd_max" data="10"/><numeric name="jaxwaiter_qdd_max" data="50"/>
    <numeric name="jaxwaiter_qddd_max" data="5000"/>
  </custom>
  <worldbody><body name="sled" pos="0 0 0.5">
    <joint name="x" type="{jtype}" axis="{axis}"/>
    <inertial pos="0 0 0" mass="10" diaginertia="0.1 0.1 0.1"/>
    <body name="tray"><inertial pos="0 0 -0.005" mass="1" diaginertia="0.01 0.01 0.01"/></body>
  </body></worldbody>
</mujoco>
"""


def one_joint_scenario(tmp_path, cup, jtype="slide", axis="1 0 0"):
    """A tray on one slide (along x) or hinge (about z) joint carrying one cup at the tray origin."""
    path = tmp_path / f"{jtype}.xml"
    path.write_text(SLIDE.format(jtype=jtype, axis=axis))
    data = {
        "robot": {"file": str(path), "ee_link": "tray"},
        "tray": {"extent": [-0.5, 0.5, -0.5, 0.5]},
        "cups": [{"name": "c", "position": [0.0, 0.0], **cup}],
        "start": {"q": [0.0]}, "goal": {"q": [1.0]}, "ocp": {"N": 80},
    }
    return scenario_from_dict(data)


def pulse(a, tr=0.05, th=0.3, N=80):
    """Rest-to-rest joint trajectory: acceleration ramps to +a (tr), holds (th), ramps to -a,
    holds, ramps to 0; piecewise-constant jerk on N intervals (a Solution-like namespace)."""
    T = 4 * tr + 2 * th
    h = T / N
    tm = (np.arange(N) + 0.5) * h
    J = a / tr
    u = np.select([tm < tr, tm < tr + th, tm < 3 * tr + th, tm < 3 * tr + 2 * th], [J, 0.0, -J, 0.0], J)
    q, qd, qdd = [0.0], [0.0], [0.0]
    for j in u:
        q.append(q[-1] + h * qd[-1] + h * h / 2 * qdd[-1] + h**3 / 6 * j)
        qd.append(qd[-1] + h * qdd[-1] + h * h / 2 * j)
        qdd.append(qdd[-1] + h * j)
    col = lambda x: np.asarray(x)[:, None]
    return SimpleNamespace(time=np.linspace(0, T, N + 1), q=col(q), qd=col(qd), qdd=col(qdd), u=col(u), t_e=T)


def model_margins(scen, sol, scale, n=600):
    """Max over the trajectory of jaxwaiter's four margins [k] at time scaling ``scale``."""
    from jaxwaiter.verification.replay import trajectory_from_solution

    traj = trajectory_from_solution(sol)
    ts = jnp.linspace(0.0, float(sol.t_e) / scale, n)
    m = jax.vmap(lambda t: contact_margins(contact_wrenches_tray(scen.robot, scen.cups, *reference(traj, scale, t, 0.0)), scen.cups))(ts)
    return {k: np.max(np.asarray(getattr(m, k)), axis=0) for k in ("lift", "slip", "tip", "twist")}


# ---------------------------------------------------------------- closed-form calibration


def test_cup_on_accelerating_tray_slides_at_mu0(tmp_path):
    """Pure translation: |f_t| / f_z = a / g, so the cup must start sliding at a = mu0 g."""
    mu0 = 0.5
    scen = one_joint_scenario(tmp_path, {"mass": 0.12, "height": 0.06, "footprint_radius": 0.025, "mu0": mu0})
    sol = pulse(mu0 * G_REF)
    ratios = np.array([0.90, 0.95, 0.98, 1.02, 1.05])  # a / (mu0 g)
    v = verify(scen, sol, sweep=Sweep(scale=tuple(np.sqrt(ratios))), tail=0.3)
    slip = v.slip_mm[:, 0]
    assert np.all(slip[ratios < 1] < 0.05), slip  # sticks to within 50 um up to 98 % of mu0 g
    assert np.all(slip[ratios > 1] > 1.0), slip  # slides from 102 % on
    assert np.all(v.tilt_deg < 0.5) and not np.any(v.fallen)


def test_tall_narrow_cup_tips_exactly_when_the_tip_margin_is_violated(tmp_path):
    """h_c / r0 = 5 and mu0 = 1: tipping (a = g r0 / h_c) comes long before sliding (a = g).
    The acceleration points at a rim sphere, where the support polygon reaches r0."""
    cup = {"mass": 0.2, "height": 0.2, "footprint_radius": 0.02, "mu0": 1.0}
    scen = one_joint_scenario(tmp_path, cup)
    a_tip = G_REF * 0.02 / 0.1
    sol = pulse(a_tip)
    ratios = np.array([0.90, 0.95, 1.05, 1.10])  # tolerance reached: 5 % (at 0.98 the soft bed lets it tilt > 1 deg)
    scales = np.sqrt(ratios)
    v = verify(scen, sol, sweep=Sweep(scale=tuple(scales)), tail=0.3)
    tipped = v.tilt_deg[:, 0] > 1.0
    violated = np.array([model_margins(scen, sol, s)["tip"][0] > 0 for s in scales])
    np.testing.assert_array_equal(tipped, violated, err_msg=f"tilt {v.tilt_deg[:, 0]}")
    np.testing.assert_array_equal(tipped, ratios > 1)
    assert np.all(v.tilt_deg[ratios < 1, 0] < 0.5), v.tilt_deg  # below the threshold it stands
    assert np.all(v.slip_mm[ratios < 1, 0] < 0.05)  # standing, it does not slide either


def test_twisting_starts_at_the_models_limit(tmp_path):
    """A tray rotating about the cup's axis: the cup needs M_z = I_zz alpha and no force, so it
    must start twisting where the model's twist margin ((2/3) mu0 r0 f_z) turns positive. The
    simulated onset is a creep, not a break-away (about 0.3 deg at 2 % past the limit, 0.5 deg
    at 5 %, growing with the excess, over the 0.2 s hold); below the limit it holds."""
    m, r0, mu0, izz = 0.12, 0.03, 0.5, 0.00108
    cup = {"mass": m, "com_height": 0.03, "inertia": [izz / 2, izz / 2, izz], "footprint_radius": r0, "mu0": mu0}
    scen = one_joint_scenario(tmp_path, cup, jtype="hinge", axis="0 0 1")
    alpha = 2.0 / 3.0 * mu0 * r0 * m * G_REF / izz
    sol = pulse(alpha, th=0.2)
    ratios = np.array([0.90, 1.05, 1.20])
    v = verify(scen, sol, sweep=Sweep(scale=tuple(np.sqrt(ratios))), tail=0.3)
    twist = v.twist_deg[:, 0]
    violated = np.array([model_margins(scen, sol, np.sqrt(r))["twist"][0] > 0 for r in ratios])
    np.testing.assert_array_equal(violated, ratios > 1)
    assert twist[0] < 0.05, twist  # holds below the limit
    assert twist[1] > 0.3 and twist[2] > twist[1], twist  # twists above it, more the more it exceeds
    assert np.all(v.slip_mm < 1.0) and np.all(v.tilt_deg < 0.5)


def test_cpu_and_mjx_backends_agree(tmp_path):
    """Same scene, same inputs: C MuJoCo (float64) and MJX on the CPU (float64)."""
    scen = one_joint_scenario(tmp_path, {"mass": 0.12, "height": 0.06, "footprint_radius": 0.025, "mu0": 0.5})
    sol = pulse(0.5 * G_REF, th=0.1)
    sweep = Sweep(scale=(np.sqrt(0.95), np.sqrt(1.05)))
    a = verify(scen, sol, sweep=sweep, tail=0.1, backend="cpu", record_every=10)
    b = verify(scen, sol, sweep=sweep, tail=0.1, backend="mjx", record_every=10)
    assert a.slip_mm[1, 0] > 1.0  # one sliding, one sticking case
    np.testing.assert_allclose(b.slip_mm, a.slip_mm, rtol=0.01, atol=1e-3)  # mm
    np.testing.assert_allclose(b.slip_t_mm, a.slip_t_mm, rtol=0.01, atol=1e-3)
    np.testing.assert_allclose(b.tilt_deg, a.tilt_deg, atol=1e-3)


# ---------------------------------------------------------------- the paper optimum


@pytest.fixture(scope="module")
def paper30():
    """The paper scenario at N = 30 with its default contact model ("coupled": |f_t| + |M_z| /
    ((2/3) r0) <= mu0 f_z), solved and replayed over simulated friction mu_sim = f mu0 and time
    scalings 1 and 1.1."""
    from jaxwaiter.solver.options import SolverOptions
    from jaxwaiter.solver.solve import solve

    scen = load_scenario("paper").replace(N=30)
    assert scen.contact_model == "coupled" and float(scen.slip_twist_coupling) == 1.0
    sol = solve(scen, options=SolverOptions(verbose=0).with_al(max_outer=40))
    assert int(sol.status) in (0, 4)
    mu0 = float(scen.cups.mu0[0])
    factors = (0.85, 0.9, 0.95, 0.98, 1.0, 1.02, 1.05)
    v = verify(scen, sol, sweep=Sweep(mu=tuple(mu0 * f for f in factors), scale=(1.0, 1.1)))
    return scen, sol, v, np.array(factors)


def _case(v, mu, scale):
    (b,) = np.where(np.isclose(v.cases.scale, scale) & np.isclose(v.cases.mu[:, 0], mu))[0]
    return b


def test_paper_optimum_holds_its_cups_at_mu0(paper30):
    """The first physics check: at mu_sim = mu0 no cup slips more than 1 mm, tilts more than
    1 deg or lifts (0.1 mm: the contact's soft bed)."""
    scen, _sol, v, _f = paper30
    b = _case(v, float(scen.cups.mu0[0]), 1.0)
    assert np.all(v.slip_mm[b] < 1.0) and np.all(v.tilt_deg[b] < 1.0) and np.all(v.lift_mm[b] < 0.1), v.slip_mm[b]
    assert not np.any(v.fallen[b])


def test_paper_optimum_rides_the_friction_limit(paper30):
    """The critical mu_sim (slip > 1 mm) lies within 15 % below mu0 (the optimum sits on the
    friction limit), and the trajectory played 10 % faster slips at mu0."""
    scen, _sol, v, f = paper30
    mu0 = float(scen.cups.mu0[0])
    base = np.isclose(v.cases.scale, 1.0)
    order = np.argsort(v.cases.mu[base, 0])
    slipped = (np.max(v.slip_mm[base], axis=1) > 1.0)[order]
    assert slipped[0], np.max(v.slip_mm[base], axis=1)  # 0.85 mu0 slides: the limit is within 15 %
    crit = f[np.where(~slipped)[0][0]]  # smallest factor that holds
    assert 0.85 < crit <= 1.0 and not np.any(slipped[f >= crit]), (f, np.max(v.slip_mm[base], axis=1)[order])
    assert np.max(v.slip_mm[_case(v, mu0, 1.1)]) > 1.0


def test_paper_conditions_alone_let_the_cups_creep_at_mu0(paper30):
    """Why the coupled default: with the paper's separate slip and twist conditions (contact
    model "paper", coupling 0) the optimum uses the full friction cone while also twisting, and
    MuJoCo's footprint (whose friction couples both, like any real one) slides at mu_sim = mu0;
    5 % more friction holds. Its smallest friction by the coupled model lies above mu0."""
    from jaxwaiter.dynamics.contact import required_friction
    from jaxwaiter.solver.solve import solve

    scen, sol_c, _v, _f = paper30
    paper = scen.replace(contact_model="paper")
    assert paper.contact_model == "paper"
    sol = solve(paper)  # same structure: no new compile
    assert float(sol.t_e) < float(sol_c.t_e) < 1.01 * float(sol.t_e)  # the coupling costs < 1 %
    mu0 = float(scen.cups.mu0[0])
    v = verify(paper, sol, sweep=Sweep(mu=(mu0, 1.05 * mu0)))
    assert np.max(v.slip_mm[0]) > 1.0 and np.max(v.slip_mm[1]) < 1.0, v.slip_mm
    # both optima ride the friction limit of their own model at the nodes (between them, at
    # N = 30, they need up to about 2 % more: min_friction includes the fine grid) ...
    for s_, c in ((sol, 0.0), (sol_c, 1.0)):
        at_nodes = np.max(np.asarray(required_friction(jnp.asarray(s_.wrench), scen.cups, c)))
        np.testing.assert_allclose(at_nodes, mu0, rtol=2e-3)
        assert at_nodes <= np.max(np.asarray(s_.min_friction)) < 1.05 * mu0
    # ... but at the paper's nodes the coupled condition needs more than mu0
    coupled_need = np.max(np.asarray(required_friction(jnp.asarray(sol.wrench), scen.cups, 1.0)), axis=0)
    assert np.max(coupled_need) > 1.02 * mu0, coupled_need


def test_mujoco_contact_wrench_matches_the_model_where_cups_stick(paper30):
    scen, _sol, v, _f = paper30
    assert np.all(v.slip_mm[v.wrench_case] < 1.0)
    assert np.all(v.force_rms < 0.05), v.force_rms  # RMS of |f_sim - f_model| within 5 % of m g
    assert np.all(v.moment_rms < 0.05), v.moment_rms  # and the moment within 5 % of m g r0
    # the comparison is not trivial: the model's coupled friction use (|f_t| + |M_z| / ((2/3) r0))
    # reaches mu0 f_z along the way
    w = v.wrench_model
    r0 = np.asarray(scen.cups.footprint_radius)
    use = (np.linalg.norm(w[..., :2], axis=-1) + np.abs(w[..., 5]) / (2 / 3 * r0)) / w[..., 2]
    assert np.max(use) > 0.95 * float(scen.cups.mu0[0]), np.max(use)


def test_min_friction_is_the_largest_need_over_the_nodes_and_the_fine_grid(paper30):
    """``Solution.min_friction`` against the wrenches recomputed at the exact trajectory
    (``replay.reference``, independent of the solver's interpolation) on a grid 10x finer than
    the nodes: it is their maximum of the coupled model's need, to the exactness of the grid."""
    from jaxwaiter.dynamics.contact import required_friction
    from jaxwaiter.verification.replay import trajectory_from_solution

    scen, sol, _v, _f = paper30
    traj = trajectory_from_solution(sol)
    ts = jnp.linspace(0.0, float(sol.t_e), 10 * scen.N + 1)
    w = jax.vmap(lambda t: contact_wrenches_tray(scen.robot, scen.cups, *reference(traj, 1.0, t, 0.0)))(ts)
    need = np.max(np.asarray(required_friction(w, scen.cups, 1.0)), axis=0)
    np.testing.assert_allclose(np.asarray(sol.min_friction), need, rtol=1e-6)
    # at the nodes alone the need stays within mu0 (the constraints hold there); between them it may exceed it
    at_nodes = np.max(np.asarray(required_friction(jnp.asarray(sol.wrench), scen.cups, 1.0)), axis=0)
    assert np.all(at_nodes <= float(scen.cups.mu0[0]) * (1 + 1e-5)) and np.all(np.asarray(sol.min_friction) >= at_nodes)


def test_verdict_names_the_worst_failure_and_cup():
    from jaxwaiter.verification.verdict import Thresholds, case_verdict, verdict

    def res(slip, tilt, twist, fallen):
        a = lambda x: np.asarray(x, dtype=float)
        return SimpleNamespace(slip_mm=a(slip), tilt_deg=a(tilt), twist_deg=a(twist), fallen=np.asarray(fallen),
                               cup_names=("cup1", "cup2"), cases=SimpleNamespace(n_cases=len(slip)))

    held = res([[0.42, 0.17]], [[0.03, 0.01]], [[0.2, 0.5]], [[False, False]])
    ok, line = verdict(held)
    assert ok and line == ("verdict: holds — worst slip 0.42 mm (cup1) <= 1 mm, tilt 0.03 deg (cup1) <= 1 deg, "
                           "twist 0.5 deg (cup2) <= 1 deg, none fallen")
    four = res([[0.1, 57.0], [0.1, 0.2], [0.1, 0.2], [0.3, 0.2], [0.1, 0.2]],
               [[0.1, 0.2], [0.1, 3.0], [0.1, 0.2], [0.1, 0.2], [0.1, 0.2]],
               [[0.1, 9.5], [0.1, 0.2], [0.1, 0.2], [1.5, 0.2], [0.1, 0.2]],
               [[False, False], [False, False], [True, False], [False, False], [False, False]])
    assert [case_verdict(four, b).word for b in range(5)] == ["slips", "tips", "falls", "twists", "holds"]
    assert "fallen: cup1" in case_verdict(four, 2).text
    ok, line = verdict(four)
    assert not ok and line.startswith("verdict: does not hold in 4 of 5 cases (cases 0, 1, 2, 3); case 0 slips — worst slip 57 mm (cup2) > 1 mm")
    # thresholds are options; slip 57 mm holds under a 60 mm threshold, and 0 or NaN is refused
    assert case_verdict(four, 0, Thresholds(slip_mm=60.0, twist_deg=10.0)).holds
    for bad in (0.0, float("nan"), -1.0):
        with pytest.raises(ValueError, match="threshold slip_mm"):
            Thresholds(slip_mm=bad)


def test_sweep_parsing_and_bad_input():
    name, vals = parse_sweep("mu=0.2:1.0:5")
    assert name == "mu" and np.allclose(vals, [0.2, 0.4, 0.6, 0.8, 1.0])
    assert parse_sweep("scale=0.9,1.1") == ("scale", (0.9, 1.1))
    with pytest.raises(ValueError, match="--sweep"):
        parse_sweep("friction=0.2:1:3")
    with pytest.raises(ValueError, match="backend"):
        verify(None, None, backend="gpu")


def test_cli_verify_writes_json_and_plots(paper30, tmp_path):
    import json
    import os
    import subprocess
    import sys

    from jaxwaiter.io import write_solution

    scen, sol, _v, _f = paper30
    write_solution(scen, sol, str(tmp_path))
    res = subprocess.run(
        [sys.executable, "-m", "jaxwaiter.cli", "verify", str(tmp_path / "solution.json"), "--sweep", "mu=0.45,0.6",
         "--sweep", "scale=1.0,1.1", "--out", str(tmp_path / "v")],
        capture_output=True, text=True, timeout=600, env={**os.environ, "JAX_PLATFORMS": "cpu"}, check=False,
    )
    assert res.returncode == 0, res.stdout + res.stderr
    d = json.loads((tmp_path / "v" / "verify.json").read_text())
    assert d["axes"] == {"mu": [0.45, 0.6], "scale": [1.0, 1.1]} and len(d["cases"]) == 4
    slip = {(c["mu"][0], c["scale"]): max(c["slip_mm"]) for c in d["cases"]}
    assert slip[(0.6, 1.0)] < 1.0 < slip[(0.45, 1.0)]
    for fig in ("slip_vs_mu.png", "slip_vs_scale.png", "slip_vs_time.png"):
        assert (tmp_path / "v" / fig).stat().st_size > 10_000
    # the verdict: per case in verify.json, for the sweep on the last line; mu = 0.45 slips, so
    # --check exits 1 (without it 0, above)
    for c in d["cases"]:
        held = max(c["slip_mm"]) <= 1.0 and max(c["tilt_deg"]) <= 1.0 and max(c["twist_deg"]) <= 1.0 and not any(c["fallen"])
        assert (c["verdict"] == "holds") == held, c
    bad = [i for i, c in enumerate(d["cases"]) if c["verdict"] != "holds"]
    assert bad and not d["verdict"]["holds"] and d["verdict"]["thresholds"] == {"slip_mm": 1.0, "tilt_deg": 1.0, "twist_deg": 1.0}
    last = res.stdout.strip().splitlines()[-1]
    assert last == d["verdict"]["line"] and last.startswith(f"verdict: does not hold in {len(bad)} of 4 cases"), last
    res = subprocess.run(
        [sys.executable, "-m", "jaxwaiter.cli", "verify", str(tmp_path / "solution.json"), "--sweep", "mu=0.45", "--check",
         "--no-plots", "--out", str(tmp_path / "w")],
        capture_output=True, text=True, timeout=600, env={**os.environ, "JAX_PLATFORMS": "cpu"}, check=False,
    )
    w = json.loads((tmp_path / "w" / "verify.json").read_text())["cases"][0]
    word = "falls" if any(w["fallen"]) else "slips"  # a fallen cup is named first, else the worst figure
    assert res.returncode == 1 and f"verdict: {word}" in res.stdout.strip().splitlines()[-1], res.stdout + res.stderr
    res = subprocess.run([sys.executable, "-m", "jaxwaiter.cli", "verify", str(tmp_path / "solution.json"), "--sweep", "mu=a:b"],
                         capture_output=True, text=True, timeout=300, check=False)
    assert res.returncode == 2 and "--sweep" in res.stderr and "Traceback" not in res.stderr
