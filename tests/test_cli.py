"""The ``jaxwaiter`` console script, as a user runs it."""

import json
import subprocess
import sys

import jax
import numpy as np


def _run(*args):
    return subprocess.run([sys.executable, "-m", "jaxwaiter.cli", *args], capture_output=True, text=True, timeout=1500)


def test_check_paper_prints_summary_and_static_margins():
    res = _run("check", "paper")
    assert res.returncode == 0, res.stderr
    out = res.stdout
    for word in ("joint_1", "cup1", "cup2", "slip", "tip", "twist", "lift", "OK", "cups.mu0", "contact model coupled"):
        assert word in out


def test_show_json_is_json():
    res = _run("show", "paper", "--json")
    assert res.returncode == 0, res.stderr
    d = json.loads(res.stdout)
    assert d["robot"]["joint_names"][0] == "joint_1" and d["ocp"]["N"] == 150


def test_bad_scenario_exits_2_with_a_message(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text('[robot]\nfile = "rx160"\nee_link = "nope"\n[start]\nq=[0,0,0,0,0,0]\n[goal]\nq=[0,0,0,0,0,0]\n')
    res = _run("check", str(p))
    assert res.returncode == 2
    assert "ee_link" in res.stderr and "nope" in res.stderr and "Traceback" not in res.stderr


SPINNER_TOML = """
[robot]
file = "spinner.urdf"
ee_link = "plate"
[robot.limits]
qddd_max = [5000.0]
[tray]
extent = [-0.3, 0.3, -0.3, 0.3]
[[cups]]
position = [0.0, 0.0]
mass = 0.2
footprint_radius = 0.03
mu0 = 0.4
height = 0.05
[start]
q = [0.0]
[goal]
q = [1.5]
[ocp]
N = 16
k = 0.0
"""


def test_solve_prints_progress_from_inside_the_compiled_solver(tmp_path):
    """Progress lines (iteration, t_e, violation, KKT) come from host callbacks inside the
    compiled solver; such a program is never put in the persistent compilation cache, so this
    runs on the cheap one-joint arm of the solver tests from a TOML file."""
    from test_solver import SPINNER

    (tmp_path / "spinner.urdf").write_text(SPINNER.format(vel=50.0, radius=0.2))
    (tmp_path / "spinner.toml").write_text(SPINNER_TOML)
    res = _run("solve", str(tmp_path / "spinner.toml"), "--out", str(tmp_path / "out"))
    assert res.returncode == 0, res.stdout + res.stderr
    lines = [ln for ln in res.stdout.splitlines() if ln.strip().startswith("iter ")]  # one per interior-point iteration
    assert lines and all("t_e" in ln and "violation" in ln and "kkt" in ln for ln in lines), res.stdout
    d = json.loads((tmp_path / "out" / "solution.json").read_text())
    # one line per evaluated iterate: the start, one per step, and the converged point
    assert d["status"] == "converged" and d["outer_iterations"] == len(lines) - 1


def test_solve_writes_solution_feedforward_and_figures(tmp_path):
    out = tmp_path / "paper"
    # --quiet: the solver program of jw.solve (no progress callbacks), which the persistent
    # compilation cache shares with the other tests of the paper scenario at N = 30
    res = _run("solve", "paper", "--N", "30", "--quiet", "--out", str(out))
    assert res.returncode == 0, res.stdout + res.stderr
    assert not any(ln.strip().startswith(("iter ", "outer ")) for ln in res.stdout.splitlines())  # --quiet: no progress lines
    assert "Newton steps" in res.stdout  # the summary
    d = json.loads((out / "solution.json").read_text())
    assert d["status"] in ("converged", "acceptable")
    assert d["max_violation_nodes"] <= 1e-6
    assert len(d["q"]) == 31 and len(d["q"][0]) == 6 and len(d["u"]) == 30
    assert 0.5 < d["t_e"] < 3.0
    rows = (out / "feedforward.csv").read_text().strip().splitlines()
    assert rows[0].startswith("time,q_joint_1") and len(rows) == 32
    for fig in ("fig3_joints.png", "fig4_jerk.png", "fig5_torques.png", "fig6_forces.png", "fig7_tip_twist.png"):
        assert (out / fig).stat().st_size > 10_000
    # the file reads back into the scenario it was solved for and an equal solution
    from jaxwaiter.io import read_solution
    from jaxwaiter.problem import node_constraints

    scen, sol = read_solution(str(out))
    assert scen.N == 30 and scen.cup_names == tuple(d["cup_names"])
    np.testing.assert_allclose(np.asarray(sol.q), np.asarray(d["q"]), rtol=0, atol=0)
    # the stored margins are those of the stored state in the re-loaded scenario
    marg = np.asarray(jax.vmap(lambda x: node_constraints(scen, x))(sol.s))
    np.testing.assert_allclose(marg, np.asarray(sol.node_margins), atol=1e-9)
    # the contact model (the default, coupled) and the smallest friction that holds each cup by it,
    # in the file, the summary and read back
    assert d["contact_model"] == "coupled" == scen.contact_model and d["scenario_resolved"]["ocp"]["contact_model"] == "coupled"
    # it rides mu0 = 0.5 at the nodes; between them, at N = 30, it needs up to 1.9 % more (measured)
    assert len(d["min_friction"]) == 2 and 0.5 * (1 - 2e-3) < max(d["min_friction"]) <= 0.5 * 1.05
    np.testing.assert_allclose(np.asarray(sol.min_friction), d["min_friction"], rtol=0)
    line = next(ln for ln in res.stdout.splitlines() if ln.startswith("friction"))
    assert "coupled contact model" in line and f"cup1 {d['min_friction'][0]:.4f}" in line, line
    # files that predate the contact model's name read by their coupling number, or as the paper's model
    for ocp, model in (({"slip_twist_coupling": 1.0}, "coupled"), ({"slip_twist_coupling": 0.0}, "paper"), ({}, "paper")):
        old = json.loads(json.dumps(d))
        old["scenario_resolved"]["ocp"] = {"N": 30, "k": 1e-6, **ocp}
        del old["contact_model"], old["min_friction"]
        (tmp_path / "old.json").write_text(json.dumps(old))
        scen_old, sol_old = read_solution(str(tmp_path / "old.json"))
        assert scen_old.contact_model == model and sol_old.min_friction is None
    old["scenario_resolved"]["ocp"] = {"N": 30, "k": 1e-6, "contact_model": "coupled", "slip_twist_coupling": 0.0}
    (tmp_path / "old.json").write_text(json.dumps(old))
    try:
        read_solution(str(tmp_path / "old.json"))
        raise AssertionError("a contact model that contradicts its coupling number was accepted")
    except ValueError as exc:
        assert "slip_twist_coupling" in str(exc) and "coupled" in str(exc)


def test_contact_model_option_and_bad_name(tmp_path):
    res = _run("solve", "paper", "--contact-model", "coulomb", "--out", str(tmp_path))
    assert res.returncode == 2 and "--contact-model" in res.stderr and "coupled" in res.stderr and "Traceback" not in res.stderr
    from test_solver import SPINNER

    (tmp_path / "spinner.urdf").write_text(SPINNER.format(vel=50.0, radius=0.2))
    (tmp_path / "s.toml").write_text(SPINNER_TOML.replace("k = 0.0", 'k = 0.0\ncontact_model = "rigid"'))
    res = _run("check", str(tmp_path / "s.toml"))
    assert res.returncode == 2 and "ocp.contact_model = 'rigid' is invalid" in res.stderr and "'paper'" in res.stderr, res.stderr
