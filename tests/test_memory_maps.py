"""Memory mappings under Linux's default limit (the bounded program cache), the loader's checks
in ``with_params`` (concrete: an error; traced: the sweep's ``invalid`` rows), and the reason of
every stop at the iteration cap."""

import json
import os
import subprocess
import sys
import tomllib

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxwaiter as jw
from jaxwaiter import _cache
from jaxwaiter._pytree import replace
from jaxwaiter.errors import ScenarioError
from jaxwaiter.scenario.scenario import builtin_scenario_path, scenario_from_dict, scenario_valid
from jaxwaiter.solver.init import initial_guess
from jaxwaiter.studies.params import with_params

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
HAS_PROC = _cache.map_count() is not None
LIMIT = 7000
"""Mappings above its start the study process may use. At N = 10 the largest program (the
reverse-mode gradient of the paper solve) adds about 2,900 and the sequence's programs together
about 9,000: the cache makes room for the largest program it has seen so far, so the limit
leaves room for a first program larger than that, and older programs must still go."""


@pytest.fixture(scope="module")
def paper():
    return replace(jw.load_scenario("paper"), N=10)


# --- memory mappings ------------------------------------------------------------------------


@pytest.mark.skipif(not HAS_PROC, reason="needs /proc/self/maps (Linux)")
def test_dropping_a_compiled_program_gives_its_mappings_back(paper):
    # a first program and run pay the process's one-time mappings (runtime threads, allocator)
    warm, _ = _cache.compiled("test_warm", lambda sc: initial_guess(sc, margin=0.2), (), paper)
    warm(paper)
    del warm
    _cache.clear()
    base = _cache.map_count()
    exe, seconds = _cache.compiled("test_init", lambda sc: initial_guess(sc, margin=0.1), (), paper)
    grown = _cache.map_count()
    assert exe(paper).s.shape == (11, 19)
    added = _cache.info()["program_maps"]
    assert added > 100 and abs(added - (grown - base)) < 0.1 * added  # the program's kernels are mapped, and counted
    again, seconds_again = _cache.compiled("test_init", lambda sc: initial_guess(sc, margin=0.1), (), paper)
    assert again is exe and seconds_again == 0.0  # same structure: the held program
    del exe, again
    _cache.clear()
    assert _cache.map_count() < base + 0.2 * added  # dropped and freed: the mappings went away


@pytest.mark.skipif(not HAS_PROC, reason="needs /proc/self/maps (Linux)")
def test_least_recently_used_programs_are_dropped_when_the_budget_is_reached(paper, monkeypatch):
    _cache.clear()
    prog = lambda sc: initial_guess(sc, margin=0.1)  # noqa: E731
    _cache.compiled("a", prog, (), paper)
    _cache.compiled("b", prog, (), paper)
    _cache.compiled("a", prog, (), paper)  # "a" used last: "b" is the least recently used
    info = _cache.info()
    assert info["programs"] == 2
    # a limit that leaves room for the process as it is and half a program more: one must go
    monkeypatch.setenv("JAXWAITER_MAP_LIMIT", str(int((info["maps"] + info["largest"] // 2) / _cache.MAP_FRACTION) + 1))
    dropped = info["dropped"]
    _cache.compiled("c", prog, (), paper)
    names = [k[0] for k in _cache._PROGRAMS]
    assert "b" not in names and names[-1] == "c" and _cache.info()["dropped"] > dropped
    monkeypatch.setenv("JAXWAITER_MAP_LIMIT", "-3")
    with pytest.raises(ScenarioError, match=r"JAXWAITER_MAP_LIMIT = '-3'.*positive integer"):
        _cache.map_limit()
    _cache.clear()


@pytest.mark.skipif(not HAS_PROC, reason="needs /proc/self/maps (Linux)")
def test_every_study_in_one_process_stays_under_the_mapping_limit(tmp_path):
    """solve paper, ur5e, panda, sweep, d t_e*/d scenario, design_layout, solve paper again: one
    process whose program cache must keep under a limit of LIMIT mappings above its start (a
    few small programs: least recently used ones are dropped and reloaded), never above it nor
    above 60,000 (sampled every 0.2 s and after each step), with the same results."""
    out = tmp_path / "maps.json"
    env = {**os.environ, "PYTHONPATH": ROOT + os.pathsep + os.environ.get("PYTHONPATH", "")}
    env.pop("JAXWAITER_MAP_LIMIT", None)
    proc = subprocess.run(
        [sys.executable, os.path.join(ROOT, "scripts", "memory_maps.py"), "--N", "10", "--sweep-cases", "2",
         "--design-steps", "2", "--json", str(out), "--limit-above-start", str(LIMIT), "--fail-above", "60000"],
        env=env, capture_output=True, text=True, timeout=3000,
    )
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    data = json.loads(out.read_text())
    rows = {r["step"]: r for r in data["rows"]}
    assert list(rows) == ["solve paper", "solve ur5e", "solve panda", "sweep paper mu0", "d t_e*/d scenario",
                          "design_layout", "solve paper again"]
    assert data["map_limit"] == data["start"] + LIMIT
    for r in rows.values():
        assert r["maps"] < data["map_limit"] and r["peak"] < 60000, r
        assert r["status"] and all(s in ("converged", "acceptable") for s in r["status"].split(",")), r
    assert rows["solve paper again"]["dropped"] > 0  # the limit was reached: programs were dropped ...
    assert rows["solve paper again"]["t_e"] == pytest.approx(rows["solve paper"]["t_e"], rel=1e-12)  # ... and reloaded


# --- with_params validates what the loader validates ----------------------------------------


def _loader_error(edit) -> str:
    with open(builtin_scenario_path("paper"), "rb") as fh:
        d = tomllib.load(fh)
    edit(d)
    with pytest.raises(ScenarioError) as info:
        scenario_from_dict(d, check_static=False)
    return str(info.value)


@pytest.mark.parametrize(
    "params, edit",
    [
        ({"x.cup1": 0.27}, lambda d: d["cups"][0].update(position=[0.27, 0.075])),
        ({"position.cup2": [0.19, 0.06]}, lambda d: d["cups"][1].update(position=[0.19, 0.06])),
        ({"y.cup2": -0.12}, lambda d: d["cups"][1].update(position=[0.185, -0.12])),
        ({"footprint_radius.cup1": 0.1}, lambda d: d["cups"][0].update(footprint_radius=0.1)),
    ],
)
def test_with_params_refuses_what_the_loader_refuses_with_the_same_message(paper, params, edit):
    with pytest.raises(ScenarioError) as info:
        with_params(paper, params)
    assert str(info.value) == _loader_error(edit)


@pytest.mark.parametrize(
    "params, words",
    [
        ({"mu0": -0.1}, ["cups[0].mu0 (cup1)", "-0.1", "positive"]),
        ({"mu0.cup2": 0.0}, ["cups[1].mu0 (cup2)", "0.0", "positive"]),
        ({"mass.cup1": -0.2}, ["cups[0].mass (cup1)", "-0.2", "positive"]),
        ({"com_height": 0.0}, ["cups[0].com_height (cup1)", "positive"]),
        ({"mu0": float("nan")}, ["cups[0].mu0 (cup1)", "nan"]),
        ({"qd_max_scale": -1.0}, ["limits.qd_max[0] (joint_1)", "positive limit"]),
        ({"tau_max.joint_3": 0.0}, ["limits.tau_max[2] (joint_3)", "0.0", "positive limit"]),
    ],
)
def test_with_params_names_the_field_and_value_of_a_bad_number(paper, params, words):
    with pytest.raises(ScenarioError) as info:
        with_params(paper, params)
    for w in words:
        assert w in str(info.value)


def test_traced_values_give_a_validity_mask_equal_to_the_closed_form(paper):
    r0, xmax = float(paper.cups.footprint_radius[0]), float(paper.tray_extent[1])
    mu = jnp.array([0.5, 1e-3, 0.0, -0.2, 2.0])
    x = jnp.array([0.185, xmax - r0 - 1e-4, xmax - r0 + 1e-4, 0.2, 0.185])
    ok = jax.jit(jax.vmap(lambda m, xx: scenario_valid(with_params(paper, {"mu0": m, "x.cup1": xx}))))(mu, x)
    expected = (np.asarray(mu) > 0) & (np.asarray(x) + r0 <= xmax)
    np.testing.assert_array_equal(np.asarray(ok), expected)
    # the overlap check under vmap: cup2 moved to (0.185, y), cup1 at (0.185, 0.075), radii 0.025
    y = jnp.array([-0.075, 0.0, 0.024, 0.026, 0.12])
    ok = jax.vmap(lambda yy: scenario_valid(with_params(paper, {"y.cup2": yy})))(y)
    dist = np.abs(0.075 - np.asarray(y))
    np.testing.assert_array_equal(np.asarray(ok), (dist >= 0.05) & (np.asarray(y) - 0.025 >= -0.13))
    assert bool(scenario_valid(paper))


def test_sweep_reports_an_invalid_case_and_solves_the_others(paper):
    res = jw.sweep(paper, {"x.cup1": [0.185, 0.27]}, progress=False)
    good, bad = res.rows
    assert good["status"] in ("converged", "acceptable") and good["t_e"] > 0 and good["reason"] == ""
    assert bad["status"] == "invalid" and bad["t_e"] is None and np.isnan(res.t_e[1]) and bad["iterations"] == 0
    assert bad["reason"] == _loader_error(lambda d: d["cups"][0].update(position=[0.27, 0.075]))
    assert int(res.status[1]) == int(jw.Status.INVALID) and not res.ok[1]
    assert "invalid" in res.table()
    np.testing.assert_allclose(good["t_e"], float(jw.solve(paper).t_e), rtol=1e-9)


# --- every stop at the iteration cap says why -----------------------------------------------


def test_a_stop_at_the_iteration_cap_names_violation_kkt_and_the_largest_constraint(paper):
    # (no retry with the exact step: the sweep below does not retry, and its row must match)
    opts = jw.SolverOptions().with_ip(max_iterations=3, exact_retry=False)
    sol = jw.solve(paper, options=opts)
    assert int(sol.status) == int(jw.Status.MAX_ITERATIONS)
    assert sol.reason and sol.reason in sol.message
    assert "3 interior-point iterations" in sol.reason
    assert f"violation {float(sol.max_violation):.2e}" in sol.reason
    assert f"KKT {float(sol.kkt):.2e}" in sol.reason
    # the largest constraint, against the arrays of the solution
    largest = max(np.max(sol.node_margins), np.max(sol.jerk_margins), np.max(np.abs(sol.terminal_residual)))
    assert f"= {largest:+.2e}" in sol.reason
    if largest == np.max(sol.node_margins):
        i, r = np.unravel_index(np.argmax(sol.node_margins), np.shape(sol.node_margins))
        assert f"{sol.constraint_names[r]} at node {i}" in sol.reason
    # the sweep's row of the same case carries the same reason
    res = jw.sweep(paper, mu0=[float(paper.cups.mu0[0])], options=opts, progress=False)
    assert res.rows[0]["status"] == "max_iterations" and res.rows[0]["reason"] == sol.reason
