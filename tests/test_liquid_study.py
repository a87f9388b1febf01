"""The SPH study (jaxwaiter.liquid.study, scripts/liquid_study.py): overflowing batches are run
again with larger lists, and the study script writes its JSON and markdown. Coarse, CPU."""

import importlib.util
import json
import os

import numpy as np

from jaxwaiter.liquid import study


def _rest_motion(path, t_e=0.005, dt=0.002):
    n = int(round((t_e + 0.02) / dt)) + 2
    z = np.zeros((n, 3))
    study.save_motion(path, {"t": np.arange(n) * dt, "rot": np.stack([np.eye(3)] * n), "pos": z, "vel": z,
                             "acc": z, "omega": z, "alpha": z, "gravity": np.array([0.0, 0.0, -9.81])}, t_e)
    return path


def test_run_case_reruns_an_overflowing_batch_with_larger_lists(tmp_path):
    """At 0.6 x the default sizes the lists of the cup at rest (dx = 10 mm) are too short: the
    first attempt overflows, the second (sized from the first's peak needs) does not, and the
    result is the sound second attempt with both attempts listed."""
    f = _rest_motion(str(tmp_path / "rest.npz"))
    r = study.run_case(f, [0.03], 0.01, None, 0.005, capacity=0.6)
    first, second = r["attempts"]  # exactly two
    assert first["overflow_fills"] == [0.03] and first["peak"][0] > first["max_neighbors"]
    assert second["overflow_fills"] == [] and second["capacity"] >= 1.5 * first["capacity"]
    assert second["max_neighbors"] >= first["peak"][0]
    assert r["sound"] and r["fills"][0]["sound"] and not r["fills"][0]["overflow"] and r["fills"][0]["n_lost"] == 0
    assert r["fills"][0]["n_spilled"] == 0


def test_study_script_writes_json_and_markdown(tmp_path, capsys):
    spec = importlib.util.spec_from_file_location(
        "liquid_study", os.path.join(os.path.dirname(__file__), "..", "scripts", "liquid_study.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    f = _rest_motion(str(tmp_path / "rest.npz"))
    out = tmp_path / "out"
    assert mod.main(["--motion", f"rest={f}", "--fill", "0.03", "--dx", "0.01", "--t-after", "0.005",
                     "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "estimated" in text
    res = json.loads((out / "liquid_study.json").read_text())
    case = res["cases"]["rest"]
    assert case["sound"] and case["h_crit_bracket"] == [0.03, None]
    md = (out / "liquid_study.md").read_text()
    assert "| rest | 10 |" in md and "| rest | 30.0 |" in md
