"""The constraint layout (``jaxwaiter.layout``, ``problem.NODE_ROW_FAMILIES``): every consumer
reads the node rows' groups from it, so a new group of node rows is one entry in
``NODE_ROW_FAMILIES``. The end-to-end check adds a toy group (a joint speed cap) in a fresh
process and finds it in the solution's margins, in the solve's physics and in the CLI summary."""

import json
import os
import subprocess
import sys
import textwrap

import jax.numpy as jnp
import numpy as np
import pytest

import jaxwaiter as jw
from jaxwaiter import problem
from jaxwaiter.layout import ConstraintLayout

HERE = os.path.dirname(__file__)


def _node_state(scen, seed=0):
    n = scen.robot.n_joints
    rng = np.random.default_rng(seed)
    return jnp.asarray(np.concatenate([np.asarray(scen.q0) + 0.1 * rng.standard_normal(n), 0.3 * rng.standard_normal(2 * n), [1.5]]))


@pytest.mark.parametrize("name", ["paper", "panda"])
def test_layout_covers_every_node_row_and_reads_back_its_names(name):
    scen = jw.load_scenario(name).replace(N=4)
    layout = problem.constraint_layout(scen)
    c = problem.node_constraints(scen, _node_state(scen))
    assert layout.size == c.shape[0] == len(problem.constraint_names(scen))
    again = ConstraintLayout.from_names(layout.names, layout.units)
    assert again == layout
    # the joint groups have one row per joint, the cup groups one per cup (slip: one per sense
    # of the twist)
    for g in problem.NODE_GROUPS:
        assert layout.group(g).members == scen.robot.joint_names
    for g in problem.CUP_GROUPS:
        cw = tuple(f"{c}/cw" for c in scen.cup_names) if g == "slip" else ()
        assert layout.group(g).members == scen.cup_names + cw
    # a row found by name is the row of that condition: the speed row of joint 2 moves with qd_2 only
    x = _node_state(scen)
    n = scen.robot.n_joints
    dx = jnp.zeros_like(x).at[n + 2].set(1e-3)  # q'_2
    diff = np.asarray(problem.node_constraints(scen, x + dx) - problem.node_constraints(scen, x))
    j2 = scen.robot.joint_names[2]
    assert diff[layout.row("qd_pos", j2)] > 0 > diff[layout.row("qd_neg", j2)]
    for g in ("q_max", "q_min", "qd_pos", "qd_neg"):
        others = [i for i in layout.group(g).index if i != layout.row(g, j2)]
        assert np.all(diff[others] == 0.0), g


def test_newton_euler_rows_are_exactly_the_rows_that_read_torques_and_wrenches():
    scen = jw.load_scenario("paper").replace(N=4)
    layout = problem.constraint_layout(scen)
    x = _node_state(scen, 1)
    ph = problem.joint_physical(scen, x)
    tau, wrench = problem.torques_and_wrenches(scen, ph.q, ph.qd, ph.qdd)
    base = problem.node_constraints_from(scen, ph, tau, wrench)
    moved = problem.node_constraints_from(scen, ph, 1.3 * tau + 1.0, 1.2 * wrench + 0.5)
    changed = np.flatnonzero(np.abs(np.asarray(moved - base)) > 0)
    ne = problem.newton_euler_rows(scen)
    np.testing.assert_array_equal(changed, np.arange(ne.start, ne.stop))
    np.testing.assert_array_equal(changed, layout.indices("tau_pos", "tau_neg", *problem.CUP_GROUPS))


def test_rows_of_stage_dynamics_join_their_group_and_bad_layouts_are_refused():
    scen = jw.load_scenario("paper").replace(N=4)
    layout = problem.constraint_layout(scen, ["lift:slosh@1", "rim:slosh@1", "lift:slosh@2"])
    assert layout.size == len(problem.constraint_names(scen)) + 3
    assert layout.group("lift").members[-2:] == ("slosh@1", "slosh@2")
    assert layout.names[-3:] == ("lift:slosh@1", "rim:slosh@1", "lift:slosh@2")
    margins = np.full((5, layout.size), -1.0)
    margins[3, layout.row("rim", "slosh@1")] = 0.25
    assert layout.worst(margins)["rim"] == 0.25 and layout.worst(margins)["lift"] == -1.0
    assert layout.active_fractions(margins)["rim"] == pytest.approx(0.2)
    with pytest.raises(KeyError, match="no constraint group 'spill'"):
        layout.group("spill")
    with pytest.raises(ValueError, match="margins have 3 rows"):
        layout.worst(np.zeros((2, 3)))
    g = layout.groups[0]
    with pytest.raises(ValueError, match="exactly one group"):
        ConstraintLayout((g, g.__class__("other", g.index, g.members)))


TOY = textwrap.dedent('''
    import json, sys
    import jax.numpy as jnp
    import jaxwaiter as jw
    from jaxwaiter import problem
    from jaxwaiter.cli import main

    CAP = 2.0  # rad/s, below the joint's own speed limit

    def cap_rows(scenario, ph, tau, wrench):
        return (jnp.abs(ph.qd) / CAP - 1.0,)

    # the one place a new group of node rows is declared
    problem.NODE_ROW_FAMILIES = problem.NODE_ROW_FAMILIES + (
        problem.NodeRowFamily((("speed_cap", "2 rad/s"),), lambda s: True, lambda s: list(s.robot.joint_names), cap_rows),)

    path, out = sys.argv[1], sys.argv[2]
    sol = jw.solve(jw.load_scenario(path))
    m = sol.margins("speed_cap")
    json.dump({"status": int(sol.status), "t_e": float(sol.t_e), "max_qd": float(abs(sol.qd).max()),
               "cap_worst": float(m.max()), "names": list(sol.constraint_names),
               "active": sol.active_fractions()}, open(out + ".json", "w"))
    sys.exit(main(["solve", path, "--out", out, "--no-plots", "--quiet"]))
''')


def test_a_new_group_of_node_rows_is_one_entry_and_reaches_the_solution_and_the_summary(tmp_path):
    from test_compliance import SPIN_TOML
    from test_solver import SPINNER

    (tmp_path / "spinner.urdf").write_text(SPINNER.format(vel=3.0, radius=0.3))
    # the flexible spinner of the compliance tests, rigid: its scenario without the [compliance] table
    toml = SPIN_TOML.split("[compliance]")[0].format(N=16)
    path = tmp_path / "spinner.toml"
    path.write_text(toml)
    script = tmp_path / "toy.py"
    script.write_text(TOY)
    out = tmp_path / "out"
    # its own program cache: the patched family is not in the package's source, whose digest keys
    # the stored programs, so the toy program must not be stored where the suite's other solves look
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([os.path.dirname(HERE), os.environ.get("PYTHONPATH", "")]),
               JAXWAITER_CACHE_DIR=str(tmp_path / "cache"))
    res = subprocess.run([sys.executable, str(script), str(path), str(out)], capture_output=True, text=True, env=env, timeout=900)
    assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-3000:]
    got = json.loads((tmp_path / "out.json").read_text())
    assert got["status"] == int(jw.Status.CONVERGED)
    assert "speed_cap:j1" in got["names"] or any(n.startswith("speed_cap:") for n in got["names"])
    # the cap holds and binds: the time-optimal motion runs at the capped speed
    assert got["max_qd"] <= 2.0 * (1 + 1e-6)
    assert got["cap_worst"] > -1e-4 and got["active"]["speed_cap"] > 0
    assert "speed_cap" in res.stdout.split("status", 1)[1], res.stdout[-1500:]
    # without the toy group the joint's own limit (3 rad/s) binds instead, so the cap made a difference
    base = jw.solve(jw.load_scenario(str(path)))
    assert float(np.max(np.abs(base.qd))) > 2.2 and float(base.t_e) < got["t_e"]
    assert "speed_cap" not in base.layout
