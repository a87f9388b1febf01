"""`jaxwaiter slosh` on a small trajectory (a slow feasible N = 10 motion, no solve)."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxwaiter.cli import main
from jaxwaiter.io import write_solution
from jaxwaiter.liquid.slosh_ocp import SloshAwareResult, as_solution
from jaxwaiter.scenario.scenario import load_scenario
from jaxwaiter.solver.init import initial_guess


def test_slosh_model_only_writes_json_and_motion(tmp_path, capsys):
    scen = load_scenario("paper").replace(N=10)
    g = jax.jit(lambda sc: initial_guess(sc, margin=0.05))(scen)
    res = SloshAwareResult(g.s, g.v, float(g.s[0, -1]), None, float("nan"), 0.0, True, "initial guess", 0, 0.0)
    _, sol = as_solution(scen, 0.03, res)
    write_solution(scen, sol, str(tmp_path))
    rc = main(["slosh", str(tmp_path / "solution.json"), "--fill", "0.02,0.05", "--model-only", "--no-plots"])
    assert rc == 0
    with open(tmp_path / "slosh.json") as fh:
        d = json.load(fh)
    assert [m["fill"] for m in d["model"]] == [0.02, 0.05]
    # a slow motion sloshes a little: the surface rises above the fill but stays in the cup
    for m in d["model"]:
        assert m["fill"] < m["rim_max"] < 0.088 and not m["spills"]
    mot = np.load(d["motion_file"])
    assert mot["rot"].shape[1:] == (3, 3) and abs(float(mot["t_e"]) - float(sol.t_e)) < 1e-12
    np.testing.assert_allclose(jnp.linalg.det(mot["rot"]), 1.0, atol=1e-9)
    assert "t_e" in capsys.readouterr().out


@pytest.mark.parametrize("args, message", [
    (["--fill", "0.2"], "--fill = '0.2' is invalid: heights in (0, 0.088) m"),
    (["--fill", "a:b"], "--fill = 'a:b' is invalid"),
    (["--vibration", "5"], "--vibration = '5' is invalid: F,A with F > 0 Hz"),
])
def test_slosh_bad_arguments_are_clear_errors(tmp_path, capsys, args, message):
    rc = main(["slosh", str(tmp_path), "--model-only", *args])
    err = capsys.readouterr().err
    assert rc == 2 and message in err and "Traceback" not in err
