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
    for word in ("joint_1", "cup1", "cup2", "slip", "tip", "twist", "lift", "OK", "cups.mu0"):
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


def test_solve_prints_progress_between_cached_programs_and_a_second_process_loads_them(tmp_path):
    """The iterations run as host-side chunks of one cacheable program, with a progress line
    (iteration, t_e, violation, KKT) after each: shown on a terminal, or with
    JAXWAITER_PROGRESS=on, and off a terminal only the one summary line. A second process with
    the same cache directory loads every program (serialized StableHLO, then JAX's persistent
    compilation cache) instead of tracing and compiling it. The cheap one-joint arm of the
    solver tests, from a TOML file, in a fresh cache directory."""
    import os
    import re

    from test_solver import SPINNER

    (tmp_path / "spinner.urdf").write_text(SPINNER.format(vel=50.0, radius=0.2))
    (tmp_path / "spinner.toml").write_text(SPINNER_TOML)
    env = dict(os.environ, JAXWAITER_CACHE_DIR=str(tmp_path / "cache"))
    env.pop("JAXWAITER_PROGRESS", None)

    def run(out, **extra):
        cmd = [sys.executable, "-m", "jaxwaiter.cli", "solve", str(tmp_path / "spinner.toml"), "--out", str(tmp_path / out), "--no-plots"]
        return subprocess.run(cmd, capture_output=True, text=True, timeout=1500, env=dict(env, **extra))

    first = run("first")  # stdout is a pipe: no progress lines, one summary of the programs
    assert first.returncode == 0, first.stdout + first.stderr
    assert not any(ln.strip().startswith("iter ") for ln in first.stdout.splitlines()), first.stdout
    assert re.search(r"^programs: 4 in [\d.]+ s", first.stdout, re.M), first.stdout
    second = run("second", JAXWAITER_PROGRESS="on")
    assert second.returncode == 0, second.stdout + second.stderr
    out = second.stdout
    assert "tracing" not in out, out  # every program deserialized, none traced again
    assert re.search(r"^loading solver: [\d.]+ s \(from the cache\)$", out, re.M), out
    lines = [ln for ln in out.splitlines() if ln.strip().startswith("iter ")]  # one per interior-point iteration
    assert lines and all("t_e" in ln and "violation" in ln and "kkt" in ln for ln in lines), out
    d1 = json.loads((tmp_path / "first" / "solution.json").read_text())
    d2 = json.loads((tmp_path / "second" / "solution.json").read_text())
    # one line per evaluated iterate: the start, one per step, and the converged point
    assert d2["status"] == "converged" and d2["outer_iterations"] == len(lines) - 1
    assert d2["t_e"] == d1["t_e"] and d2["outer_iterations"] == d1["outer_iterations"]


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
