"""The ``jaxwaiter`` console script, as a user runs it."""

import json
import subprocess
import sys


def _run(*args):
    return subprocess.run([sys.executable, "-m", "jaxwaiter.cli", *args], capture_output=True, text=True, timeout=300)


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
