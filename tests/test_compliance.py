"""Flexible joints (``dynamics.compliance``, ``solver.compliant``, ``verification.compliant``):
the deflection states against C MuJoCo's simulation of the same compliant arm driven by the
same motor trajectory, the ``[compliance]`` table's errors, and a small compliance-aware solve
whose link-side motion is re-simulated in C MuJoCo."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from test_solver import SPINNER

from jaxwaiter._pytree import replace
from jaxwaiter.dynamics import compliance as C
from jaxwaiter.errors import ScenarioError
from jaxwaiter.scenario.scenario import load_scenario, scenario_from_dict
from jaxwaiter.solver import dynamics as dy
from jaxwaiter.solver.compliant import link_rows, motor_scenario, motor_trajectory, solve_compliant
from jaxwaiter.solver.ip import stage_constraints
from jaxwaiter.solver.init import initial_guess
from jaxwaiter.solver.options import SolverOptions
from jaxwaiter.solver.status import Status
from jaxwaiter.verification import compliant as V
from jaxwaiter.verification import replay as R


def _trajectory(s, v, n):
    te = float(s[0, 3 * n])
    N = v.shape[0]
    return R.Trajectory(jnp.linspace(0.0, te, N + 1), s[:, :n], s[:, n : 2 * n] / te, s[:, 2 * n : 3 * n] / te**2, v / te**3)


def test_deflection_of_the_paper_arm_matches_mujoco():
    """The six-joint RX160 stand-in with the cups, the default start motion played 2.5x faster
    (t_e 1.2 s, tray deflections of several mrad): the link positions of the interval steps
    (RK4 at 12 substeps, M held per interval) against C MuJoCo (implicit-fast, dt = 0.05 ms, the links driven
    by position + velocity actuators kp = K, kv = D). Tolerance: 3 % of the largest deflection
    swing (measured: joint 1 within 6e-4 rad at dt = 0.25 ms, MuJoCo's own first-order step error; far
    below at 0.05 ms)."""
    scen = replace(load_scenario("paper_compliant"), N=20)
    comp = replace(scen.compliance, substeps=12)
    n = 6
    dyn = C.compliant_dynamics(scen, comp)
    g = jax.jit(initial_guess)(scen)
    s = g.s.at[:, 3 * n].multiply(0.4)
    ss = np.asarray(jax.jit(lambda a, b: dy.rollout(dyn, a, b))(jnp.concatenate([s[0], dyn.start_extra]), g.v))
    te = float(ss[0, 3 * n])
    per = int(round(te / scen.N / 5e-5))  # MuJoCo steps per interval: the nodes on the step grid
    dt = te / scen.N / per
    settle = 6000 * dt
    t = np.arange(6000 + scen.N * per + 2) * dt
    q_l, _ = V.link_trajectory(scen, comp, _trajectory(jnp.asarray(ss), g.v, n), t, settle, dt)
    idx = 6000 + per * np.arange(scen.N + 1)
    mine = ss[:, :n] - ss[:, 3 * n + 1 : 4 * n + 1]
    swing = np.max(np.abs(ss[:, 3 * n + 1 : 4 * n + 1] - ss[0, 3 * n + 1 : 4 * n + 1]))
    assert swing > 1e-3  # a motion that really deflects the joints
    err = np.max(np.abs(mine - q_l[idx]))
    assert err <= 0.03 * swing, (np.max(np.abs(mine - q_l[idx]), axis=0), swing)


@pytest.mark.parametrize("table, field", [
    ({"stiffness": 1e5, "damping": 10.0}, "compliance.residual_acc_max"),
    ({"stiffness": [1e5, 1e5], "damping": 10.0, "residual_acc_max": 1.0}, "compliance.stiffness"),
    ({"stiffness": [1e5, 1e5, -1.0, 1e5, 1e5, 1e5], "damping": 10.0, "residual_acc_max": 1.0}, "compliance.stiffness[2]"),
    ({"stiffness": 1e5, "damping": -1.0, "residual_acc_max": 1.0}, "compliance.damping[0]"),
    ({"stiffness": 1e5, "damping": 1.0, "residual_acc_max": 0.0}, "compliance.residual_acc_max"),
    ({"stiffness": 1e5, "damping": 1.0, "residual_acc_max": 1.0, "substeps": 0}, "compliance.substeps"),
    ({"stiffness": 1e5, "damping": 1.0, "residual_acc_max": 1.0, "stifness": 1.0}, "compliance.stifness"),
    ("stiff", "compliance"),
])
def test_compliance_table_errors_name_the_field(table, field):
    import tomllib

    from jaxwaiter.scenario.scenario import builtin_scenario_path

    with open(builtin_scenario_path("paper"), "rb") as f:
        data = tomllib.load(f)
    data["compliance"] = table
    with pytest.raises(ScenarioError) as e:
        scenario_from_dict(data, check_static=False)
    assert str(e.value).startswith(f"{field} = ")


def test_paper_table_frequencies_in_the_stated_band():
    """docs/scenario.md: the stand-in's numbers give first natural frequencies of the loaded arm
    of 8-20 Hz (at q0)."""
    scen = load_scenario("paper_compliant")
    f = C.natural_frequencies(scen, scen.compliance)
    assert 8.0 <= f[0] <= 12.0 and np.all(f[:4] <= 20.0), f


SPIN_N, SPIN_K, SPIN_D, SPIN_A = 16, 40.0, 0.2, 0.6
SPIN_TOML = """name = "flex_spinner"
[robot]
file = "spinner.urdf"
ee_link = "plate"
limits = {{ qddd_max = [60.0] }}
[tray]
extent = [-0.1, 0.1, -0.1, 0.1]
[[cups]]
position = [0.0, 0.0]
mass = 0.2
footprint_radius = 0.03
mu0 = 0.5
height = 0.05
[start]
q = [0.0]
[goal]
q = [1.5]
[ocp]
N = {N}
k = 0.0
[compliance]
stiffness = {K}
damping = {D}
residual_acc_max = {A}
"""


@pytest.fixture(scope="module")
def spinner_solve(tmp_path_factory):
    """One joint (inertia 0.011 kg m^2 + the cup on a 0.3 m lever), a soft joint (about 5 Hz
    with the cup), a cup at mu0 = 0.5 and a residual acceleration limit of 0.6 m/s^2; the
    scenario file's path and the solve."""
    tmp = tmp_path_factory.mktemp("flex")
    (tmp / "spinner.urdf").write_text(SPINNER.format(vel=3.0, radius=0.3))
    path = tmp / "flex_spinner.toml"
    path.write_text(SPIN_TOML.format(N=SPIN_N, K=SPIN_K, D=SPIN_D, A=SPIN_A))
    scen = load_scenario(str(path))
    return scen, solve_compliant(scen, SolverOptions()), path


def test_compliance_aware_solve_holds_its_rows_in_a_mujoco_replay(spinner_solve):
    """The solve converges with the link-side cup rows and the residual row satisfied; C
    MuJoCo then drives the compliant joint by the planned motor motion, and from its link
    motion the cup's friction demand (tangential over normal contact force of the rigidly
    carried cup, the slip row's physics) stays below mu0 within 2 %, and the plate's
    acceleration after the stop below the residual limit (the bound neglects damping)."""
    scen, res, _ = spinner_solve
    sol = res.solution
    assert int(sol.status) == Status.CONVERGED and float(sol.max_violation) <= 1e-6
    rows = np.asarray(link_rows(res))
    assert np.max(rows) <= 1e-6
    c = stage_constraints(motor_scenario(scen), jnp.asarray(res.states), jnp.asarray(sol.v), res.dynamics)
    assert max(float(jnp.max(c.node)), float(jnp.max(c.interval))) >= -1e-3  # time-optimal: some row is active
    tr = motor_trajectory(res)
    traj = R.Trajectory(*(jnp.asarray(tr[k]) for k in ("time", "q", "qd", "qdd", "u")))
    dt, settle = 2e-4, 0.1
    t = np.arange(int((settle + res.t_e + 2.0) / dt)) * dt
    q_l, qd_l = V.link_trajectory(scen, scen.compliance, traj, t, settle, dt)
    r = 0.3
    acc = np.gradient(qd_l[:, 0], dt)
    after = t > settle + res.t_e
    a_tray = np.hypot(r * acc, r * qd_l[:, 0] ** 2)
    assert np.max(a_tray[after]) <= SPIN_A * 1.02, np.max(a_tray[after])
    during = ~after & (t > settle)
    g = 9.81
    demand = a_tray[during] / g  # |f_t| / f_z of a cup rigidly carried on the level plate
    assert np.max(demand) <= 0.5 * 1.02, np.max(demand)


def test_cli_solve_runs_the_compliance_aware_problem(spinner_solve, tmp_path, capsys):
    """``jaxwaiter solve`` on a scenario with a [compliance] table: the rigid optimum in
    OUT/rigid, the compliance-aware one (the same t_e as ``solve_compliant``, no faster than the
    rigid one: on this arm a motor-side limit binds both, so they agree to round-off) in OUT with
    its deflection states, and the summary says so."""
    import json

    from jaxwaiter.cli import main

    scen, res, path = spinner_solve
    out = tmp_path / "out"
    assert main(["solve", str(path), "--out", str(out), "--quiet", "--no-plots"]) == 0
    text = capsys.readouterr().out
    assert "compliance-aware optimum" in text
    flex = json.loads((out / "solution.json").read_text())
    rigid = json.loads((out / "rigid" / "solution.json").read_text())
    assert abs(flex["t_e"] - res.t_e) <= 1e-9 * res.t_e
    assert flex["t_e"] >= rigid["t_e"] * (1.0 - 1e-6)
    assert np.allclose(flex["extra_states"], np.asarray(res.solution.extra_states))
    from jaxwaiter.io import read_solution
    assert np.allclose(np.asarray(read_solution(str(out))[1].extra_states), np.asarray(res.solution.extra_states))  # read back
    # the friction each cup needs on the link-side tray (its slip row holds: at most mu0), printed
    mu0 = float(np.asarray(scen.cups.mu0)[0])
    assert res.min_friction.shape == (1,) and 0.0 < res.min_friction[0] <= mu0 * (1 + 1e-6)
    assert f"from mu = {scen.cup_names[0]} {res.min_friction[0]:.4f}" in text


def test_cli_verify_replays_the_compliance_aware_plan_on_the_flexible_arm(spinner_solve, tmp_path, capsys):
    """``jaxwaiter verify OUT`` of a compliance-aware solution replays it on the flexible arm
    (the written scenario keeps its cups and its [compliance] table): it says so, the cup holds
    (the plan keeps the link-side slip row), and MuJoCo's contact force on the cup matches the
    model wrench of the simulated link-side motion (an independent check that the cups rode
    the flexible arm's tray); ``--rigid-arm`` replays the same plan on the rigid arm."""
    import json

    from jaxwaiter.cli import main

    out = tmp_path / "out"
    assert main(["solve", str(spinner_solve[2]), "--out", str(out), "--quiet", "--no-plots"]) == 0
    capsys.readouterr()
    assert main(["verify", str(out), "--no-plots", "--check"]) == 0
    text = capsys.readouterr().out
    assert "on the flexible arm" in text
    rep = json.loads((out / "verify.json").read_text())
    assert rep["arm"] == "flexible" and rep["verdict"]["holds"], rep["verdict"]
    assert max(rep["wrench"]["force_rms_over_mg"]) <= 0.05, rep["wrench"]
    assert main(["verify", str(out), "--no-plots", "--rigid-arm", "--out", str(tmp_path / "rigid_arm")]) == 0
    assert "on the rigid arm" in capsys.readouterr().out
    assert json.loads((tmp_path / "rigid_arm" / "verify.json").read_text())["arm"] == "rigid"
    assert main(["verify", str(out), "--sweep", "mu=0.3,0.5"]) == 2
    assert "--rigid-arm" in capsys.readouterr().err


def _two_joint_compliant_arm(tmp_path, substeps: int):
    """A two-joint arm with two cups and flexible joints (the curvature tests' scene)."""
    from test_scenario import TWO_JOINT_URDF

    (tmp_path / "arm.urdf").write_text(TWO_JOINT_URDF.format(name="arm"))
    cup = {"mass": 0.3, "footprint_radius": 0.03, "mu0": 0.5, "height": 0.08}
    return scenario_from_dict({
        "robot": {"file": str(tmp_path / "arm.urdf"), "ee_link": "tool", "limits": {"qddd_max": [40.0, 40.0]}},
        "tray": {"extent": [-0.15, 0.15, -0.15, 0.15]},
        "cups": [{**cup, "position": [0.05, 0.02]}, {**cup, "position": [-0.06, -0.04], "mass": 0.2}],
        "start": {"q": [0.0, 0.0]}, "goal": {"q": [1.0, 0.1]}, "ocp": {"N": 4, "k": 0.0},
        "compliance": {"stiffness": [300.0, 200.0], "damping": [1.0, 0.5], "residual_acc_max": 0.5, "substeps": substeps},
    }, base_dir=str(tmp_path))


def test_structured_link_row_hessian_equals_autodiff_of_the_node_rows(tmp_path):
    """``compliance.node_derivatives`` (the link-side cup rows through the inverse dynamics,
    affine in the link acceleration, with the forward dynamics implicit) against plain
    forward-over-reverse autodiff of ``node_rows``: a two-joint arm (yaw, then pitch: the mass
    matrix and the gravity torques depend on the pose) with two cups, at random states with
    deflections, at the goal node (the residual row live) and before it; any missing or
    wrongly signed term of the chain rule shows up here."""
    from jaxwaiter._xla import jit as jw_jit
    from jaxwaiter.solver.row_derivatives import value_jacobian_hessian

    scen = _two_joint_compliant_arm(tmp_path, substeps=4)
    dyn = C.compliant_dynamics(scen)
    assert dyn.node_derivatives is C.node_derivatives
    n, rng = 2, np.random.default_rng(11)
    structured = jw_jit(lambda x, z, p: C.node_derivatives(x, z, p))
    autodiff = jw_jit(lambda x, z, p: value_jacobian_hessian(lambda y: C.node_rows(y, p), x, z, True))
    for clock in (1.0, 0.5):
        te = rng.uniform(0.8, 1.5)
        s = jnp.asarray(np.concatenate([[0.3, 0.4] + rng.uniform(-0.5, 0.5, n), te * rng.uniform(-1.5, 1.5, n), te**2 * rng.uniform(-6, 6, n),
                                        [te], rng.uniform(-0.02, 0.02, n), rng.uniform(-0.1, 0.1, n), [clock]]))
        z = jnp.asarray(rng.uniform(0.1, 2.0, 4 * 2 + 1))
        for a, b, tol in zip(structured(s, z, dyn.params), autodiff(s, z, dyn.params), (1e-12, 1e-10, 1e-10)):
            scale = float(jnp.max(jnp.abs(b)))
            assert scale > 0.0
            np.testing.assert_allclose(a, b, rtol=tol, atol=tol * scale)


def test_structured_step_curvature_equals_autodiff_of_the_step(tmp_path):
    """``compliance.step_curvature`` (forward over reverse through the RK4 substeps with the held
    mass matrix's inverse as an input, its own curvature added from the Newton-Euler torques to
    second order) against plain forward-over-reverse autodiff of the whole step
    (``solver.dynamics.curvature`` with ``step_curvature = None``): the two-joint arm with two
    cups, at random states with deflections and random costates."""
    from jaxwaiter._xla import jit as jw_jit

    scen = _two_joint_compliant_arm(tmp_path, substeps=3)
    dyn = C.compliant_dynamics(scen)
    assert dyn.step_curvature is C.step_curvature
    plain = replace(dyn, step_curvature=None)
    n, rng = 2, np.random.default_rng(5)
    structured = jw_jit(lambda d, s, v, lam: dy.curvature(d, s, v, lam))
    ss, vv = [], []
    for _ in range(3):
        te = rng.uniform(0.8, 1.5)
        ss.append(np.concatenate([[0.3, 0.4] + rng.uniform(-0.5, 0.5, n), te * rng.uniform(-1.5, 1.5, n), te**2 * rng.uniform(-6, 6, n),
                                  [te], rng.uniform(-0.02, 0.02, n), rng.uniform(-0.1, 0.1, n), [0.25]]))
        vv.append(te**3 * rng.uniform(-20, 20, n))
    s, v = jnp.asarray(np.stack(ss + ss[:1])), jnp.asarray(np.stack(vv))
    lam = jnp.asarray(rng.uniform(-2.0, 2.0, (3, 5 * n + 2)))
    a, b = structured(dyn, s, v, lam), structured(plain, s, v, lam)
    for k in range(3):
        scale = float(jnp.max(jnp.abs(b[k])))
        assert scale > 0.0
        np.testing.assert_allclose(a[k], b[k], rtol=1e-10, atol=1e-10 * scale)


def test_animation_replays_the_plan_on_the_flexible_arm(spinner_solve):
    """The animation's replay of a scenario with a [compliance] table (``animation.motion`` with
    ``flexible``): the tray where C MuJoCo's flexible replay (``verify_compliant``) puts the
    links, not where the motor angles would (the rigid replay's), and the cups of that replay on
    it (the compliance-aware plan holds them: within 1 mm of their place at the end)."""
    from jaxwaiter.animation.motion import motion
    from jaxwaiter.dynamics.kinematics import tray_pose

    scen, res, _ = spinner_solve
    settle, tail = 0.2, 0.5
    times = np.linspace(-settle, res.t_e + tail, 24)
    flex = motion(scen, res.solution, times, replay=True, settle=settle, tail=tail, flexible=True)
    rigid = motion(scen, res.solution, times, replay=True, settle=settle, tail=tail)
    rep = V.verify_compliant(scen, res.solution, scen.compliance, settle=settle, tail=tail)
    dt = rep["time"][1] - rep["time"][0]
    idx = np.clip(np.round((times - rep["time"][0]) / dt).astype(int), 0, len(rep["time"]) - 1)  # the nearest replay step
    want = np.asarray(jax.vmap(lambda q: tray_pose(scen.robot, q).pos)(jnp.asarray(rep["q_link"][idx])))
    np.testing.assert_allclose(flex.tray_pos, want, atol=1e-9)
    assert np.max(np.linalg.norm(flex.tray_pos - rigid.tray_pos, axis=1)) > 1e-4  # the deflection shows
    rest = np.concatenate([np.asarray(scen.cups.position).reshape(-1, 2), np.asarray(scen.cups.com_height).reshape(-1, 1)], axis=1)
    on_tray = flex.tray_pos[-1] + rest @ flex.tray_rot[-1].T
    assert np.max(np.linalg.norm(flex.cup_com[-1] - on_tray, axis=-1)) < 1e-3
