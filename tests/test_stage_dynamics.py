"""Nonlinear stage dynamics in the interior point (``solver/dynamics.py``): the triple integrator
given as a general step reproduces the linear path, and a one-joint time-optimal problem with a
pendulum payload (two extra states, RK4 per interval, a node bound on the swing angle, optionally
the pendulum at rest at the end) against CasADi + Ipopt and against the KKT conditions of a
Lagrangian written out in plain jnp."""


import jax
import jax.numpy as jnp
import numpy as np
import pytest
from isolated import run_oracle
from test_solver import SPINNER

import jaxwaiter as jw
from jaxwaiter.problem import integrator_matrices
from jaxwaiter.scenario.scenario import scenario_from_dict
from jaxwaiter.solver import dynamics as dy
from jaxwaiter.solver.types import Multipliers
from jaxwaiter.solver.kkt import zero_multipliers
from jaxwaiter.solver.init import initial_guess
from jaxwaiter.solver.ip import interior_point, stage_constraints
from jaxwaiter.solver.options import SolverOptions
from jaxwaiter.solver.status import Status

N, SUB = 20, 2
V_MAX, J_MAX, Q_GOAL = 2.0, 40.0, 2.0
G_L, DAMPING, R_L, PHI_MAX = 9.81 / 0.5, 1.0, 1.0, 0.3  # g / L [1/s^2], c [1/s], lever / L, [rad]
INERTIA = 0.001 + 1.0 * 0.1**2  # [kg m^2] the spinner's arm about its axis (URDF: izz + m r^2)


@pytest.fixture(scope="module")
def spinner(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("spinner")
    (tmp / "spinner.urdf").write_text(SPINNER.format(vel=V_MAX, radius=0.0))
    return scenario_from_dict({"robot": {"file": str(tmp / "spinner.urdf"), "ee_link": "plate", "limits": {"qddd_max": [J_MAX]}},
                               "tray": {"extent": [-0.3, 0.3, -0.3, 0.3]}, "cups": [], "start": {"q": [0.0]},
                               "goal": {"q": [Q_GOAL]}, "ocp": {"N": N, "k": 0.0}}, base_dir=str(tmp))


def _integrator_step(s, v, params):
    a, b = integrator_matrices(1, N, dtype=s.dtype)
    return a @ s + b @ v


def _pendulum_rhs(x, v, p):
    """d/dtau of (q, q', q'', t_e, phi, phi'): the pivot accelerated by the joint, r q'' / t_e^2."""
    q, qp, qpp, te, phi, phip = (x[i] for i in range(6))
    phipp = -te**2 * p[0] * jnp.sin(phi) - p[1] * te * phip - p[2] * qpp * jnp.cos(phi)
    return jnp.stack([qp, qpp, v[0], 0.0 * te, phip, phipp])


def _pendulum_step(s, v, p):
    h = 1.0 / (N * SUB)
    for _ in range(SUB):
        k1 = _pendulum_rhs(s, v, p)
        k2 = _pendulum_rhs(s + h / 2 * k1, v, p)
        k3 = _pendulum_rhs(s + h / 2 * k2, v, p)
        k4 = _pendulum_rhs(s + h * k3, v, p)
        s = s + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return s


def _swing_bound(s, p):
    return jnp.stack([s[4] / p[3] - 1.0, -s[4] / p[3] - 1.0])


def _at_rest(s, p):
    return s[4:6]


def _pendulum(terminal: bool):
    return dy.Nonlinear(step=_pendulum_step, params=jnp.array([G_L, DAMPING, R_L, PHI_MAX]), n_extra=2,
                        node_rows=_swing_bound, terminal_rows=_at_rest if terminal else None)


_solve = jw.jit(lambda scen, dyn, s0, v0, lam0, opts: interior_point(scen, s0, v0, lam0, 1.0, opts, dyn=dyn), static_argnums=5)


def _pendulum_solve(scen, terminal: bool, opts):
    dyn = _pendulum(terminal)
    g = jax.jit(initial_guess)(scen)
    s0 = dy.rollout(dyn, jnp.concatenate([g.s[0], jnp.zeros(2)]), g.v)
    c0 = stage_constraints(scen, s0, g.v, dyn)
    assert float(jnp.max(c0.node)) < 0.0  # the slow quintic swings less than PHI_MAX: an interior start
    st = _solve(scen, dyn, s0, g.v, Multipliers(*(jnp.zeros_like(c) for c in c0)), opts)
    ref = run_oracle("casadi_pendulum.py", N=N, sub=SUB, k=0.0, g_l=G_L, c=DAMPING, r_l=R_L, phi_max=PHI_MAX, q_goal=Q_GOAL,
                     q_min=-6.0, q_max=6.0, qd_max=V_MAX, qddd_max=J_MAX, inertia=INERTIA, tau_max=1000.0, terminal=int(terminal),
                     s0=np.asarray(s0), v0=np.asarray(g.v)[:, 0])
    return st, ref


@pytest.fixture(scope="module")
def swing(spinner):
    return _pendulum_solve(spinner, False, SolverOptions())


def test_integrator_as_a_general_step_reproduces_the_linear_path(spinner):
    g = jax.jit(initial_guess)(spinner)
    lam0 = zero_multipliers(spinner, g.s, g.v)
    # one form of the rows for both (by default the problem's own dynamics take the slack form,
    # nonlinear stage dynamics the strictly feasible one)
    opts = SolverOptions().with_ip(slacks=False)
    lin = _solve(spinner, dy.LINEAR, g.s, g.v, lam0, opts)
    gen = _solve(spinner, dy.Nonlinear(step=_integrator_step), g.s, g.v, lam0, opts)
    assert Status(int(lin.status)) == Status.CONVERGED and Status(int(gen.status)) == Status.CONVERGED
    assert int(gen.outer) == int(lin.outer)
    assert abs(float(gen.s[0, 3]) - float(lin.s[0, 3])) <= 1e-9
    # the two programs round differently (measured at XLA:CPU level 0: 3e-6 on jerks of 40 where
    # the optimum is flat in them; identical at the default level): same path to 1e-6 of J_MAX
    np.testing.assert_allclose(gen.v, lin.v, rtol=0, atol=1e-6 * J_MAX)


def test_pendulum_payload_matches_ipopt(swing):
    st, ref = swing
    assert Status(int(st.status)) == Status.CONVERGED and float(st.kkt) <= 1e-6 and float(st.violation) <= 1e-6
    assert bool(ref["success"])
    assert float(jnp.max(jnp.abs(st.s[:, 4]))) >= PHI_MAX - 1e-6  # the swing bound is active
    # the optimum is longer than the rigid one (1.449 s): the payload limits the motion
    assert float(st.s[0, 3]) > 1.5
    assert abs(float(st.s[0, 3]) / float(ref["t_e"]) - 1.0) <= 1e-8
    np.testing.assert_allclose(st.s, ref["s"], rtol=0, atol=1e-5)


def _plain_rows(s, v):
    """(node [N+1, 10], interval [N, 2], terminal [5]) of the pendulum problem, written out."""
    q, qp, qpp, te, phi = s[:, 0], s[:, 1], s[:, 2], s[0, 3], s[:, 4]
    qd, tau, u = qp / te, INERTIA * qpp / te**2, v[:, 0] / te**3
    one = jnp.ones_like(q)
    node = jnp.stack([(q - 6.0) / 12.0, (-6.0 - q) / 12.0, qd / V_MAX - 1.0, -qd / V_MAX - 1.0, -one, -one,
                      tau / 1000.0 - 1.0, -tau / 1000.0 - 1.0, phi / PHI_MAX - 1.0, -phi / PHI_MAX - 1.0], axis=1)
    interval = jnp.stack([u / J_MAX - 1.0, -u / J_MAX - 1.0], axis=1)
    terminal = jnp.stack([s[-1, 0] - Q_GOAL, s[-1, 1] / (te * V_MAX), s[-1, 2] / (te**2 * 100.0)])
    return node, interval, terminal


def test_kkt_of_a_plain_lagrangian_at_the_pendulum_optimum(swing, spinner):
    """Stationarity of t_e + z^T c + lam^T r through the roll-out in (v, t_e), by autodiff of
    the rows above (checked equal to the solver's), and complementarity."""
    st, _ = swing
    z = st.lam

    def roll(v, te):
        s0 = jnp.concatenate([jnp.zeros(3), te[None], jnp.zeros(2)])

        def one(x, vk):
            x1 = _pendulum_step(x, vk, jnp.array([G_L, DAMPING, R_L]))
            return x1, x1

        return jnp.concatenate([s0[None], jax.lax.scan(one, s0, v)[1]], axis=0)

    def lagrangian(v, te):
        node, interval, terminal = _plain_rows(roll(v, te), v)
        return te + jnp.sum(z.node * node) + jnp.sum(z.interval * interval) + jnp.sum(z.terminal[:3] * terminal)

    te = st.s[0, 3]
    node, interval, terminal = _plain_rows(st.s, st.v)
    c = stage_constraints(spinner, st.s, st.v, _pendulum(False))
    for mine, theirs in zip((node, interval, terminal), c):
        np.testing.assert_allclose(mine, theirs, rtol=0, atol=1e-12)
    g_v, g_te = jax.jit(jax.grad(lagrangian, argnums=(0, 1)))(st.v, te)
    stat = max(float(jnp.max(jnp.abs(g_v))) * float(te) ** 3 * J_MAX, abs(float(g_te)) * float(te)) / max(1.0, float(te))
    assert stat <= 1e-6, stat
    assert float(jnp.max(jnp.abs(z.node * node))) <= 1e-6 and float(jnp.max(jnp.abs(z.interval * interval))) <= 1e-6
    assert float(jnp.max(z.node[:, 8:])) > 1e-3  # the swing bound carries a multiplier


def test_pendulum_at_rest_at_the_end_matches_ipopt(spinner):
    """Terminal conditions on the extra states. Through nonlinear dynamics the terminal
    penalty's curvature enters the Hessian by the costates (rho_T r), so a smaller rho_T."""
    st, ref = _pendulum_solve(spinner, True, SolverOptions().with_ip(rho_terminal=1e2))
    assert Status(int(st.status)) == Status.CONVERGED and float(st.violation) <= 1e-6
    assert bool(ref["success"])
    assert float(jnp.max(jnp.abs(st.s[-1, 4:]))) <= 1e-6
    assert abs(float(st.s[0, 3]) / float(ref["t_e"]) - 1.0) <= 1e-6
