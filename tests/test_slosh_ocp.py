"""The slosh-aware problem in the main solver (``liquid/slosh_ocp.py``): a one-joint turntable
carrying a filled paper cup off its axis. Checked against an evaluation written here: the
cup's specific force in closed form (rigid rotation), the slosh states from
``slosh_model.simulate`` of every model of the frequency band along the solution's node
trajectory, the rows recomputed from them (the filled cup standing on the tray, not lumped into
the arm), and the KKT conditions of a plain-jnp Lagrangian through the roll-out."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from test_solver import SPINNER

import jaxwaiter as jw
from jaxwaiter._pytree import replace
from jaxwaiter.dynamics.contact import contact_margins, required_friction
from jaxwaiter.errors import JaxwaiterError
from jaxwaiter.liquid import slosh_ocp as so
from jaxwaiter.liquid.geometry import PAPER_CUP
from jaxwaiter.liquid.slosh_model import cup_model, rim_height, simulate, slosh_wrench
from jaxwaiter.liquid.slosh_options import CALIBRATION, SloshOptions
from jaxwaiter.problem import (
    integrator_matrices,
    node_constraints,
    torques_and_wrenches,
)
from jaxwaiter.scenario.scenario import scenario_from_dict
from jaxwaiter.solver import dynamics as stage_dynamics
from jaxwaiter.solver.options import SolverOptions
from jaxwaiter.solver.status import Status

N, SUB = 16, 4
RADIUS, V_MAX, J_MAX, Q_GOAL = 0.35, 4.0, 60.0, 1.5  # plate off the axis (m), rad/s, rad/s^3, rad
FILL, MARGIN = 0.07, 0.005  # m
PLATE_Z = 0.05


@pytest.fixture(scope="module")
def turntable(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("turntable")
    (tmp / "spinner.urdf").write_text(SPINNER.format(vel=V_MAX, radius=RADIUS))
    cup = {"position": [0.0, 0.0], "mass": 0.05, "footprint_radius": 0.06, "mu0": 1.5, "height": 0.088}
    return scenario_from_dict({"robot": {"file": str(tmp / "spinner.urdf"), "ee_link": "plate", "limits": {"qddd_max": [J_MAX]}},
                               "tray": {"extent": [-0.3, 0.3, -0.3, 0.3]}, "cups": [cup], "start": {"q": [0.0]},
                               "goal": {"q": [Q_GOAL]}, "ocp": {"N": N, "k": 0.0}}, base_dir=str(tmp))


def _roll(v, te):
    """Node states [N+1, 4] of the one-joint triple integrator (closed-form step)."""
    a, b = integrator_matrices(1, N)

    def one(s, vk):
        s1 = a @ s + b @ vk
        return s1, s1

    s0 = jnp.concatenate([jnp.zeros(3), te[None]])
    return jnp.concatenate([s0[None], jax.lax.scan(one, s0, v)[1]])


def _bang_bang():
    """The rigid optimum in closed form: with the jerk limit alone binding (the rigid rows are
    checked to hold with slack below), rest to rest over Q_GOAL takes T = 4 (D / (2 J))^(1/3)
    with jerk +J, -J, +J on [0, T/4), [T/4, 3T/4), [3T/4, T] (the switches fall on nodes for N
    divisible by 4): (node states [N+1, 4], controls [N, 1])."""
    te = 4.0 * (Q_GOAL / (2.0 * J_MAX)) ** (1.0 / 3.0)
    k = np.arange(N)
    u = np.where((k < N // 4) | (k >= 3 * N // 4), J_MAX, -J_MAX)
    v = jnp.asarray(u * te**3)[:, None]
    return _roll(v, jnp.asarray(te)), v


@pytest.fixture(scope="module")
def solved(turntable):
    prob = so.slosh_problem(turntable, FILL, margin=MARGIN, substeps=SUB)
    res = so.solve_slosh_aware(turntable, FILL, None, margin=MARGIN, substeps=SUB)
    return prob, _bang_bang(), res


def _specific_force(q, qd, qdd, model):
    """s = R^T (a_P - g) at the slosh mass's rest point on the turntable, in closed form: the
    point turns at radius RADIUS about the vertical axis, so its tray-frame acceleration is
    alpha x r + omega x (omega x r) with r = (RADIUS, 0) and gravity -9.81 e_z."""
    one = jnp.ones_like(q)
    return jnp.stack([-qd**2 * RADIUS, qdd * RADIUS, 9.81 * one], axis=-1)


def _band():
    """The models of the default band written out: the theory's cup model with omega x each of
    the default frequency scales and the rim gain x the calibration's at the fill (clamped at
    its last filling, FILL being above it)."""
    theory = cup_model(PAPER_CUP, FILL)
    gain = max(1.0, CALIBRATION[-1][2])
    return [replace(theory, omega=theory.omega * w, rim_gain=theory.rim_gain * gain) for w in SloshOptions().omega_scales]


def _plain_rows(scen_filled, models, s, v):
    """(node [N+1, 8 + 7 M], interval [N, 2], terminal [3], slosh states [M, N+1, 4]) written out."""
    q, qp, qpp, te = s[:, 0], s[:, 1], s[:, 2], s[0, 3]
    qd, qdd, u = qp / te, qpp / te**2, v[:, 0] / te**3
    drive = _specific_force(q, qd, qdd, None)
    tau, wrench_rigid = jax.vmap(lambda a, b, c: torques_and_wrenches(scen_filled, a[None], b[None], c[None]))(q, qd, qdd)
    tau = tau[:, 0]
    one = jnp.ones_like(q)
    cols = [(q - 6.0) / 12.0, (-6.0 - q) / 12.0, qd / V_MAX - 1.0, -qd / V_MAX - 1.0, -one, -one, tau / 1000.0 - 1.0,
            -tau / 1000.0 - 1.0]
    zs = []
    for model in models:
        z = simulate(model, drive, te / N, substeps=SUB)
        wrench = wrench_rigid[:, 0] + jax.vmap(lambda zz, dd, md=model: slosh_wrench(md, zz, dd))(z, drive)
        m = jax.vmap(lambda w: contact_margins(w[None], scen_filled.cups, slip_twist_coupling=scen_filled.slip_twist_coupling))(wrench)
        # the optimiser's smooth contact rows, written out: slip as (|f_t|^2 - b^2) / (2 mu0 (m g)^2)
        # for both friction budgets b = mu0 f_z -+ c M_z / ((2/3) r0), tip as (|M_t|^2 - (r0 f_z)^2) / (2 (m g r0)^2)
        cup = scen_filled.cups
        mg, r0, mu0, c = cup.mass[0] * 9.81, cup.footprint_radius[0], cup.mu0[0], scen_filled.slip_twist_coupling
        ft2, fz, mt2, mz = jnp.sum(wrench[:, :2] ** 2, axis=1), wrench[:, 2], jnp.sum(wrench[:, 3:5] ** 2, axis=1), wrench[:, 5]
        slip = [(ft2 - (mu0 * fz - sg * c * mz / (2.0 / 3.0 * r0)) ** 2) / (2 * mu0 * mg**2) for sg in (1.0, -1.0)]
        tip = (mt2 - (r0 * fz) ** 2) / (2 * (mg * r0) ** 2)
        span = model.h_cup - model.fill
        rim = (rim_height(model, z) + MARGIN - model.h_cup) / span
        w = model.omega
        amp = jnp.sqrt(jnp.sum(z[-1, :2] ** 2) + jnp.sum(z[-1, 2:] ** 2) / w**2 + 1e-12)
        after = jnp.full(N + 1, -1.0).at[-1].set((model.fill + model.rim_gain * amp + MARGIN - model.h_cup) / span)
        cols += [m.lift[:, 0], slip[0], slip[1], tip, m.twist[:, 0], rim, after]
        zs.append(z)
    node = jnp.stack(cols, axis=1)
    interval = jnp.stack([u / J_MAX - 1.0, -u / J_MAX - 1.0], axis=1)
    terminal = jnp.stack([s[-1, 0] - Q_GOAL, s[-1, 1] / (te * V_MAX), s[-1, 2] / (te**2 * 100.0)])
    return node, interval, terminal, jnp.stack(zs)


def test_extra_states_are_the_slosh_model_along_the_solution(solved):
    _, _, res = solved
    sol = res.solution
    s = jnp.asarray(sol.s)
    te = s[0, 3]
    drive = _specific_force(s[:, 0], s[:, 1] / te, s[:, 2] / te**2, None)
    M = len(SloshOptions().omega_scales)
    assert np.shape(res.z) == (M, N + 1, 4) and np.shape(sol.extra_states) == (N + 1, so.n_extra(M))
    for j, model in enumerate(_band()):
        z_ref = simulate(model, drive, te / N, substeps=SUB)
        assert float(jnp.max(jnp.abs(z_ref))) > 1e-3  # it sloshes (mm of displacement)
        np.testing.assert_allclose(res.z[j], z_ref, rtol=0, atol=1e-8 * float(jnp.max(jnp.abs(z_ref))) + 1e-12)
    # the carried specific force at every node is the closed form's, tau the node's place
    np.testing.assert_allclose(sol.extra_states[:, 4 * M : 4 * M + 3] * 9.81, drive, rtol=0, atol=1e-10)
    np.testing.assert_allclose(sol.extra_states[:, -1], jnp.arange(N + 1) / N, rtol=0, atol=1e-12)


def test_band_rows_hold_for_every_model(solved):
    """The band's models are the theory's at omega x 0.90 / 0.95 / 1.0 with the calibrated rim
    gain; each has its own rows, and along the solution each model's surface (simulated here)
    stays below the rim minus the margin at every node and after the stop, the band's limit
    binding for at least one of them, while the theory's frequency alone is not the worst."""
    prob, _, res = solved
    names = prob.dynamics.row_names
    for w in SloshOptions().omega_scales:
        assert all(f"{r}@{w:.3g}" in names for r in so.ROW_KINDS)
    theory = cup_model(PAPER_CUP, FILL)
    np.testing.assert_allclose(prob.models.omega, theory.omega * np.asarray(SloshOptions().omega_scales), rtol=1e-14)
    s = jnp.asarray(res.solution.s)
    te = s[0, 3]
    drive = _specific_force(s[:, 0], s[:, 1] / te, s[:, 2] / te**2, None)
    limit = theory.h_cup - MARGIN
    tops = []
    for model in _band():
        z = simulate(model, drive, te / N, substeps=SUB)
        top = max(float(jnp.max(rim_height(model, z))), float(so.residual_amplitude_rim(model, z[-1])))
        assert top <= limit + 1e-6, (float(model.omega), top)
        tops.append(top)
    assert max(tops) >= limit - 1e-6 * (theory.h_cup - FILL)
    assert abs(res.rim_max - max(tops)) <= 1e-9


def test_slosh_rows_bind_where_the_rigid_optimum_spills(solved):
    """The rigid optimum of the filled cup (closed form) lifts the surface above the rim minus
    the margin; the slosh-aware one is converged, longer and holds the surface limit with it
    active."""
    prob, (s, _), res = solved
    te = s[0, 3]
    assert abs(float(s[-1, 0]) - Q_GOAL) <= 1e-12 and float(jnp.max(jnp.abs(s[-1, 1:3]))) <= 1e-12
    rigid_rows = jax.jit(jax.vmap(lambda x: node_constraints(prob.filled, x)))(s)
    assert float(jnp.max(rigid_rows)) < -0.05  # the jerk limit alone binds: the closed form is the rigid optimum
    theory = cup_model(PAPER_CUP, FILL)
    z_rigid = simulate(theory, _specific_force(s[:, 0], s[:, 1] / te, s[:, 2] / te**2, None), te / N, substeps=SUB)
    limit = theory.h_cup - MARGIN
    assert float(jnp.max(rim_height(theory, z_rigid))) > limit + 1e-3
    assert Status(int(res.solution.status)) == Status.CONVERGED, res.message
    assert res.t_e > float(te) * 1.02
    assert limit - 1e-6 * (theory.h_cup - theory.fill) <= res.rim_max <= limit + 1e-6


def test_kkt_of_a_plain_lagrangian_at_the_slosh_aware_optimum(solved):
    """Rows recomputed here equal the solver's; stationarity of t_e + z^T c + lam^T r in
    (v, t_e) through the roll-out and every model's simulation, and complementarity."""
    prob, _, res = solved
    sol = res.solution
    z = sol.multipliers
    fs = prob.filled
    models = _band()

    def lagrangian(v, te):
        node, interval, terminal, _ = _plain_rows(fs, models, _roll(v, te), v)
        return te + jnp.sum(z.node * node) + jnp.sum(z.interval * interval) + jnp.sum(z.terminal * terminal)

    s, v = jnp.asarray(sol.s), jnp.asarray(sol.v)
    te = s[0, 3]
    node, interval, terminal, _ = _plain_rows(fs, models, s, v)
    np.testing.assert_allclose(node, sol.node_margins, rtol=0, atol=1e-9)
    np.testing.assert_allclose(interval, sol.jerk_margins, rtol=0, atol=1e-12)
    assert max(float(jnp.max(node)), float(jnp.max(interval)), float(jnp.max(jnp.abs(terminal)))) <= 1e-6
    g_v, g_te = jax.jit(jax.grad(lagrangian, argnums=(0, 1)))(v, te)
    stat = max(float(jnp.max(jnp.abs(g_v))) * float(te) ** 3 * J_MAX, abs(float(g_te)) * float(te)) / max(1.0, float(te))
    assert stat <= 1e-6, stat
    assert float(jnp.max(jnp.abs(z.node * node))) <= 1e-6 and float(jnp.max(jnp.abs(z.interval * interval))) <= 1e-6
    rim_cols = [8 + 7 * j + k for j in range(len(models)) for k in (5, 6)]
    assert float(jnp.max(z.node[:, rim_cols])) > 1e-3  # the surface limit carries a multiplier


def test_structured_step_curvature_equals_autodiff(turntable):
    """``slosh_step_curvature`` (the Hessian of lambda^T f from the step's structure) against
    forward-over-reverse autodiff of the whole step, at random states (slosh states, carried
    drive, the arm moving), controls and costates."""
    prob = so.slosh_problem(turntable, FILL, margin=MARGIN, substeps=SUB)
    dyn = prob.dynamics
    assert dyn.step_curvature is not None
    plain = replace(dyn, step_curvature=None)
    ns = 4 + so.n_extra(len(SloshOptions().omega_scales))
    k = jax.random.split(jax.random.PRNGKey(3), 3)
    s = jax.random.normal(k[0], (N + 1, ns)) * 0.3
    s = s.at[:, 3].set(1.2 + 0.1 * jnp.abs(s[:, 3]))  # t_e > 0
    v = jax.random.normal(k[1], (N, 1)) * 5.0
    lam = jax.random.normal(k[2], (N, ns))
    h_ref = jax.jit(lambda: stage_dynamics.curvature(plain, s, v, lam))()
    h = jax.jit(lambda: stage_dynamics.curvature(dyn, s, v, lam))()
    assert float(jnp.max(jnp.abs(h_ref))) > 1e-3
    np.testing.assert_allclose(h, h_ref, rtol=0, atol=1e-11 * float(jnp.max(jnp.abs(h_ref))))


def _structured_against_autodiff(dyn, s, v, lam, zd):
    """Largest relative differences of the structured step Jacobian, step curvature and node-row
    derivatives of ``dyn`` against autodiff of its step and rows (each hook set to None)."""
    from jaxwaiter.solver.row_derivatives import value_jacobian_hessian

    plain = replace(dyn, step_jacobian=None, step_curvature=None, node_derivatives=None)
    rel = lambda a, b: float(jnp.max(jnp.abs(a - b))) / float(jnp.max(jnp.abs(b)))  # noqa: E731
    jac = jax.jit(lambda: (stage_dynamics.jacobians(dyn, s, v), stage_dynamics.jacobians(plain, s, v)))()
    out = {"A": rel(jac[0][0], jac[1][0]), "B": rel(jac[0][1], jac[1][1]), "defects": rel(jac[0][2], jac[1][2])}
    h = jax.jit(lambda: (stage_dynamics.curvature(dyn, s, v, lam), stage_dynamics.curvature(plain, s, v, lam)))()
    out["curvature"] = rel(*h)
    node = jax.jit(lambda: (jax.vmap(lambda x, z: dyn.node_derivatives(x, z, dyn.params))(s, zd),
                            jax.vmap(lambda x, z: value_jacobian_hessian(lambda y: dyn.node_rows(y, dyn.params), x, z, True))(s, zd)))()
    out.update(rows=rel(node[0][0], node[1][0]), rows_jacobian=rel(node[0][1], node[1][1]), rows_hessian=rel(node[0][2], node[1][2]))
    return out


@pytest.mark.parametrize("arm", ["turntable", "paper"])
def test_structured_step_and_row_derivatives_equal_autodiff(turntable, arm):
    """``slosh_step_jacobian``, ``slosh_step_curvature`` and ``slosh_node_derivatives`` (from the
    structure of the step and rows) against autodiff of the whole step and rows, at random
    states (slosh states, carried drive, the arm moving, the last node among them), controls,
    costates and duals, on the one-joint turntable and the paper's six-joint arm. The rows'
    Hessian carries the central differences of ``newton_euler.weighted_hessian`` (1e-8)."""
    scen = turntable if arm == "turntable" else jw.load_scenario("paper").replace(N=4)
    prob = so.slosh_problem(scen, FILL if arm == "turntable" else 0.05, margin=MARGIN, substeps=SUB)
    dyn, n, nn = prob.dynamics, scen.robot.n_joints, scen.N
    assert dyn.step_jacobian is not None and dyn.node_derivatives is not None
    ns = 3 * n + 1 + so.n_extra(len(SloshOptions().omega_scales))
    k = jax.random.split(jax.random.PRNGKey(7), 4)
    s = jax.random.normal(k[0], (nn + 1, ns)) * 0.3
    s = s.at[:, 3 * n].set(1.2 + 0.1 * jnp.abs(s[:, 3 * n])).at[-1, -1].set(1.0)  # t_e > 0; the last node
    v = jax.random.normal(k[1], (nn, n)) * 5.0
    lam = jax.random.normal(k[2], (nn, ns))
    zd = jnp.abs(jax.random.normal(k[3], (nn + 1, len(dyn.row_names))))
    err = _structured_against_autodiff(dyn, s, v, lam, zd)
    for key in ("A", "B", "defects", "curvature", "rows", "rows_jacobian"):
        assert err[key] <= 1e-12, (key, err)
    assert err["rows_hessian"] <= 1e-8, err


def test_written_solution_needs_the_friction_of_the_sloshing_cup(turntable, solved):
    """The written slosh-aware solution's smallest friction of the filled cup (what ``jaxwaiter
    solve --fill`` prints) is the one with the slosh reaction of every model (written out here
    from the closed-form drive and ``simulate``), not the rigid filled cup's."""
    prob, _, res = solved
    _, written = so.as_solution(turntable, FILL, res, margin=MARGIN)
    s = jnp.asarray(res.solution.s)
    te = s[0, 3]
    q, qd, qdd = s[:, 0], s[:, 1] / te, s[:, 2] / te**2
    drive = _specific_force(q, qd, qdd, None)
    _, wrench_rigid = jax.vmap(lambda a, b, c: torques_and_wrenches(prob.filled, a[None], b[None], c[None]))(q, qd, qdd)
    need = []
    for model in _band():
        z = simulate(model, drive, te / N, substeps=SUB)
        w = wrench_rigid[:, 0] + jax.vmap(lambda zz, dd, md=model: slosh_wrench(md, zz, dd))(z, drive)
        need.append(float(jnp.max(required_friction(w[:, None], prob.filled.cups, prob.filled.slip_twist_coupling))))
    rigid_need = float(jnp.max(required_friction(wrench_rigid, prob.filled.cups, prob.filled.slip_twist_coupling)))
    assert abs(max(need) - rigid_need) > 1e-3 * rigid_need  # the slosh reaction changes it
    np.testing.assert_allclose(float(written.min_friction[0]), max(need), rtol=1e-9)


def test_lumped_cup_gives_the_filled_scenarios_torques(solved):
    prob, (s, _), _ = solved
    te = s[0, 3]
    for k in (3, N // 2):
        args = (s[k, :1], s[k, 1:2] / te, s[k, 2:3] / te**2)
        np.testing.assert_allclose(torques_and_wrenches(prob.lumped, *args)[0], torques_and_wrenches(prob.filled, *args)[0],
                                   rtol=1e-12, atol=1e-12)
    assert prob.lumped.n_cups == 0 and prob.filled.n_cups == 1


def test_nonlinear_dynamics_refuse_the_augmented_lagrangian(solved):
    prob, _, res = solved
    with pytest.raises(JaxwaiterError, match="method = 'al' is invalid"):
        jw.solve(prob.lumped, options=SolverOptions(method="al"), init=res.solution, dynamics=prob.dynamics)


def test_calibration_table_is_the_recorded_fit_and_options_refuse_bad_input():
    """``CALIBRATION`` rounds the SPH fit recorded in benchmarks/; the default gain follows it
    (never below theory's), and bad options name the field."""
    import json
    import os

    path = os.path.join(os.path.dirname(__file__), "..", "benchmarks", "slosh_calibration_h200_2026-12-17.json")
    with open(path) as fh:
        fitted = json.load(fh)["fitted"]
    assert len(fitted) == len(CALIBRATION)
    for h, w, g in CALIBRATION:
        f = fitted[f"{h:.4f}"]
        assert abs(f["omega_scale"] - w) < 5e-4 and abs(f["gain_scale"] - g) < 5e-4
    # the band covers every calibrated frequency (0.906-0.959 x theory) and theory's own
    sc = SloshOptions().omega_scales
    assert min(sc) <= min(w for _, w, _ in CALIBRATION) and max(sc) >= 1.0
    assert SloshOptions().gain_at(0.05) == pytest.approx(1.159)
    assert SloshOptions().gain_at(0.03) == 1.0  # the fit's 0.998 is below theory's
    assert SloshOptions().gain_at(0.045) == pytest.approx((1.248 + 1.159) / 2)
    assert SloshOptions().gain_at(0.07) == pytest.approx(1.197)
    assert SloshOptions(gain_scale=1.3).gain_at(0.05) == 1.3
    for kw, field in (({"omega_scales": ()}, "omega_scales"), ({"omega_scales": (0.9, 0.9)}, "omega_scales"),
                      ({"gain_scale": -1.0}, "gain_scale"), ({"zeta": 1.5}, "zeta"), ({"max_iterations": 0}, "max_iterations"),
                      ({"mu_init": 0.0}, "mu_init")):
        with pytest.raises(ValueError, match=f"SloshOptions.{field} = .* is invalid"):
            SloshOptions(**kw)
