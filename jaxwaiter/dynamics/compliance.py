"""Flexible joints (Spong's model): a spring and a damper between each motor and its link.

The plan is the motor trajectory q_m(t) (the problem's joint state). Each link follows it
through the joint's torsional stiffness K [N m/rad] and damping D [N m s/rad]:

    M(q_l) q_l'' + h(q_l, q_l') = K (q_m - q_l) + D (q_m' - q_l'),     q_l = q_m - delta,

M the link-side mass matrix and h the Coriolis, centrifugal and gravity torques of the arm with
the tray and the cups rigidly attached (``newton_euler.rnea_with_cups``); the motors' own
inertia and friction act on the motor side, which the plan prescribes. The deflection
(delta, delta') per joint is carried as extra states after t_e of a ``solver.dynamics.Nonlinear``
step, in normalised time (tau = t / t_e; delta' = t_e d delta / dt), with a clock c (c' = 1, so
c = k / N at node k) that marks the goal node:

  s = (q_m, q_m', q_m'', t_e, delta [n], delta' [n], c)     [5n + 2]

The step: the triple integrator exact (``step_of_integrator``); the deflection by ``substeps``
(``Compliance.substeps``, resolved before the step is built) RK4 steps per interval of delta'' = q_m'' - t_e^2 M^-1 (K delta + D delta' / t_e - h(q_l, q_l'/t_e)),
the motor state at each stage the exact polynomial of the interval, h at every stage, M at the
link pose at the interval's start (held over the interval: M changes over an interval by
the arm's motion in 1 / N of t_e; the deflection against C MuJoCo in tests/test_compliance.py).

Node rows (<= 0): the cup conditions (``contact.contact_margins``) of the link-side tray motion
(q_l, q_l', q_l'') at every node, and at the goal node the residual vibration: after t_e the
motors hold q_e and the deflection oscillates freely about its static value delta_e; with the
undamped modes of (M_e, K) at the goal (M_e phi_i omega_i^2 = K phi_i, phi^T M_e phi = 1) each
mode's amplitude is A_i = sqrt(eta_i^2 + (eta_i' / omega_i)^2) and the tray's linear
acceleration amplitude is at most sum_i |J phi_i| omega_i^2 A_i (damping only lowers it), J the
linear Jacobian of the cups' centres of mass (the largest over the cups). The row asks this
sum, each term smoothed where its amplitude vanishes (``RESIDUAL_FLOOR``), to stay below
``residual_acc_max``.

The exact Newton step takes the node rows' dual-weighted Hessian from their structure
(``node_derivatives``: the inverse dynamics is affine in the link acceleration, the forward
dynamics enters through the implicit function theorem) instead of autodiff through the mass
matrix's solve, and the step's costate-weighted Hessian from a discrete second-order adjoint
over the RK4 stages (``step_curvature``) instead of autodiff through the whole step.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from .._pytree import pytree_dataclass
from ..errors import field_error
from ..model.cup import Cup
from ..model.robot import Robot
from ..scenario.compliance import Compliance
from ..solver.dynamics import Nonlinear, step_of_integrator
from .contact import contact_margins
from .kinematics import tray_pose
from .newton_euler import rnea_with_cups, weighted_hessian


@pytree_dataclass
class FlexParams:
    """The numbers of the compliant step (traced: new values need no recompilation)."""

    robot: Robot
    """The arm with the tray (cups separate)."""
    cups: Cup
    """The cups, rigidly attached for the link dynamics."""
    compliance: Compliance
    """Stiffness, damping, residual limit."""
    n_intervals: Any
    """[] N as a number (interval 1 / N of normalised time)."""
    coupling: Any
    """[] the scenario's slip-twist coupling of the cup conditions."""
    modal: Any
    """[n, n] Phi^T M_e: modal coordinates eta = modal @ (delta - delta_e) at the goal."""
    omega: Any
    """[n] undamped natural frequencies at the goal (rad/s)."""
    gain: Any
    """[n] |J phi_i|: the cups' largest linear acceleration per unit modal acceleration (m)."""
    delta_goal: Any
    """[n] static deflection at the goal (rad)."""


def mass_matrix(robot: Robot, cups: Cup | None, q):
    """[n, n] link-side mass matrix with the cups rigidly attached (no armature)."""
    n = q.shape[0]
    zero = jnp.zeros(n, q.dtype)
    return jax.jacfwd(lambda a: rnea_with_cups(robot, cups, q, zero, a)[0])(zero)


def bias_torques(robot: Robot, cups: Cup | None, q, qd):
    """[n] h(q, qd): Coriolis, centrifugal and gravity torques (link side, cups attached)."""
    return rnea_with_cups(robot, cups, q, qd, jnp.zeros_like(q))[0]


def mass_and_bias(robot: Robot, cups: Cup | None, q, qd):
    """(M(q) [n, n], h(q, qd) [n]) from one Newton-Euler pass and its derivative in qdd (the
    inverse dynamics is affine in qdd: its slope is M, its value at qdd = 0 is h)."""
    def tau(a):
        t = rnea_with_cups(robot, cups, q, qd, a)[0]
        return t, t

    return jax.jacfwd(tau, has_aux=True)(jnp.zeros_like(q))


def spring_driven_acceleration(robot: Robot, cups: Cup | None, stiffness, damping, q_l, qd_l, delta, delta_d, mass):
    """[n] link acceleration M(q_l)^-1 (K delta + D delta' - h(q_l, qd_l)) of Spong's model: the
    links driven by the joint springs and dampers (delta = q_motor - q_link, delta_d its rate,
    physical; ``mass``: M at q_l)."""
    torque = stiffness * delta + damping * delta_d - bias_torques(robot, cups, q_l, qd_l)
    return jnp.linalg.solve(mass, torque)


def link_acceleration(p: FlexParams, q_l, qd_l, delta, delta_d, mass):
    """[n] physical link acceleration of the compliant step (``spring_driven_acceleration``)."""
    c = p.compliance
    return spring_driven_acceleration(p.robot, p.cups, c.stiffness, c.damping, q_l, qd_l, delta, delta_d, mass)


def _split(s, n):
    return s[:n], s[n : 2 * n], s[2 * n : 3 * n], s[3 * n], s[3 * n + 1 : 4 * n + 1], s[4 * n + 1 : 5 * n + 1]


def _motor_at(s, v, theta, N):
    """(q_m, q_m', q_m'') at fraction theta of the interval (exact polynomial, N traced)."""
    n = v.shape[0]
    d = theta / N
    q, qp, qpp = s[:n], s[n : 2 * n], s[2 * n : 3 * n]
    return q + d * qp + d * d / 2 * qpp + d**3 / 6 * v, qp + d * qpp + d * d / 2 * v, qpp + d * v


def _rhs(p: FlexParams, motor, te, x, solve_mass):
    """d/dtau of x = (delta, delta') for the motor state (q_m, q_m', q_m''); ``solve_mass``
    applies M^-1 (M held over the interval) to the spring, damper and bias torques."""
    q, qp, qpp = motor
    n = q.shape[0]
    delta, ddelta = x[:n], x[n:]
    c = p.compliance
    torque = c.stiffness * delta + c.damping * (ddelta / te) - bias_torques(p.robot, p.cups, q - delta, (qp - ddelta) / te)
    return jnp.concatenate([ddelta, qpp - te * te * solve_mass(torque)])


_RK4_NODES = (0.0, 0.5, 0.5, 1.0)
"""RK4 stage nodes (fraction of a substep; stage r evaluates at x + node[r] h k_{r-1})."""
_RK4_WEIGHTS = (1.0, 2.0, 2.0, 1.0)
"""RK4 stage weights (over 6)."""


def _substep(s, v, p: FlexParams, x, j, solve_mass):
    """[2n] the deflection and its rate after RK4 substep j (of ``substeps``) from x [2n], the
    motor motion of the interval from (s [5n + 2], v [n]), ``solve_mass`` applying M^-1
    (``_rhs``)."""
    N = p.n_intervals
    h = 1.0 / p.compliance.substeps
    te = s[3 * v.shape[0]]
    node = jnp.asarray(_RK4_NODES, x.dtype)
    weight = jnp.asarray(_RK4_WEIGHTS, x.dtype)

    # the four RK4 stages as a loop over one evaluation of the right-hand side (one copy of the
    # link dynamics in the program and its derivatives instead of four)
    def stage(r, carry):
        acc, k = carry
        k = _rhs(p, _motor_at(s, v, (j + node[r]) * h, N), te, x + (node[r] * h / N) * k, solve_mass)
        return acc + weight[r] * k, k

    acc, _ = jax.lax.fori_loop(0, 4, stage, (jnp.zeros_like(x), jnp.zeros_like(x)))
    return x + (h / (6 * N)) * acc


def _deflection_end(s, v, p: FlexParams, solve_mass):
    """[2n] the deflection and its rate at the end of the interval: ``substeps`` RK4 steps
    (``_substep``) from the start's (s [5n + 2], v [n])."""
    n = v.shape[0]
    return jax.lax.fori_loop(0, p.compliance.substeps, lambda j, x: _substep(s, v, p, x, j, solve_mass), s[3 * n + 1 : 5 * n + 1])


def _start_link_pose(s, n: int):
    """[n] the link pose at the interval's start, where M is held."""
    return s[:n] - s[3 * n + 1 : 4 * n + 1]


def step(s, v, p: FlexParams):
    """The compliant stage step s_{k+1} = f(s_k, v_k) (module doc)."""
    n = v.shape[0]
    N = p.n_intervals
    mass = mass_matrix(p.robot, p.cups, _start_link_pose(s, n))
    x = _deflection_end(s, v, p, lambda t: jnp.linalg.solve(mass, t))
    head = step_of_integrator(s, v, N)
    clock = s[5 * n + 1] + 1.0 / N
    return jnp.concatenate([head[: 3 * n + 1], x, clock[None]])


def step_curvature(s, v, costate, p: FlexParams):
    """[ns + n, ns + n] the Hessian of costate^T ``step``(s, v) in (s, v)
    (``solver.dynamics.Nonlinear.step_curvature``) by a discrete second-order adjoint over the
    RK4 stages, with the held mass matrix's inverse as an input of the stages.

    Only the deflection part of the step is nonlinear (the integrator and the clock are linear).
    The 4 S stages of the S substeps are one flat sequence c_{i+1} = Phi_i(z_i), c = (x, k,
    acc) [6n] (deflection and rate, the last stage's slope, the substep's weighted slope sum),
    z_i = (c_i, w, P), w = (s, v), P = M(q0)^-1 at the interval's start pose q0 (linear in w:
    dq0/dw = E; dP/dq0_k = -B_k, B_k = P M_k P, M_k = dM/dq0_k): one evaluation of the
    right-hand side per map. A forward sweep carries the sensitivities D_i = dz_i/dw (forward
    mode, ns + n tangents), a backward sweep the adjoints mu_i = dL/dc_i of L = lambda_x^T x_S
    (reverse mode through one stage), and

        H = sum_i D_i^T grad^2 (mu_{i+1}^T Phi_i)(z_i) D_i + E^T (S + S^T - R) E,

    the first term forward over reverse of one stage along D_i (all stages at once, no loop
    around it), the second the curvature of P itself with G = dL/dP: S_kl = <G, P M_l B_k>, R
    the Hessian in q0 of <P^T G P^T, M(q0)> (forward over forward of the mass matrix, itself
    the Newton-Euler torques' forward derivative in the accelerations; XLA:CPU compiles it
    several times faster than forward over reverse). So the program holds the second
    derivative of one right-hand side, not of the loops around it nor through the mass
    matrix's solve. Equal to forward-over-reverse autodiff of the step to round-off
    (tests/test_compliance.py)."""
    n = v.shape[0]
    ns = s.shape[0]
    nw = ns + n
    dt = s.dtype
    sub = p.compliance.substeps
    q0 = _start_link_pose(s, n)
    mass_of = lambda q: mass_matrix(p.robot, p.cups, q)  # noqa: E731
    dmass = jax.jacfwd(mass_of)(q0)  # [n, n, n]: M_k = dmass[:, :, k]
    pinv = jnp.linalg.inv(mass_of(q0))
    b = jnp.einsum("ia,abk,bj->ijk", pinv, dmass, pinv)  # B_k
    eye_n = jnp.eye(n, dtype=dt)
    e = jnp.zeros((n, nw), dt).at[:, :n].set(eye_n).at[:, 3 * n + 1 : 4 * n + 1].set(-eye_n)  # dq0/dw
    t_p = -jnp.einsum("ijk,kw->wij", b, e)  # dP/dw, one [n, n] per tangent
    w = jnp.concatenate([s, v])
    eye_w = jnp.eye(nw, dtype=dt)

    def phi(c, ww, pm, i):
        # RK4 stage r = i % 4 of substep j = i // 4 on c = (x, k, acc) [6n]: the stages as one
        # flat sequence of right-hand-side evaluations (no loop inside the differentiated map)
        j, r = i // 4, i % 4
        x, k, acc = c[: 2 * n], c[2 * n : 4 * n], c[4 * n :]
        k = _rhs(p, _motor_at(ww[:ns], ww[ns:], (j + node[r]) * hs, p.n_intervals), ww[3 * n], x + (node[r] * hs / p.n_intervals) * k,
                 lambda t: pm @ t)
        acc = acc + weight[r] * k
        last = (r == 3).astype(dt)
        return jnp.concatenate([x + last * (hs / (6 * p.n_intervals)) * acc, k, (1.0 - last) * acc])

    def forward(carry, i):
        c, dc = carry  # dc [nw, 6n]: dc_i/dw, one row per tangent
        c1, dc1 = jax.vmap(lambda a, bw, t: jax.jvp(lambda c_, w_, p_: phi(c_, w_, p_, i), (c, w, pinv), (a, bw, t)), out_axes=(None, 0))(dc, eye_w, t_p)
        return (c1, dc1), (c, dc)

    hs = 1.0 / sub
    node = jnp.asarray(_RK4_NODES, dt)
    weight = jnp.asarray(_RK4_WEIGHTS, dt)
    c0 = jnp.concatenate([s[3 * n + 1 : 5 * n + 1], jnp.zeros(4 * n, dt)])
    dc0 = jnp.concatenate([eye_w[:, 3 * n + 1 : 5 * n + 1], jnp.zeros((nw, 4 * n), dt)], axis=1)
    stages = jnp.arange(4 * sub)
    _, (cs, dcs) = jax.lax.scan(forward, (c0, dc0), stages)

    def backward(carry, inp):
        mu, g = carry
        c, i = inp
        mu0, _, g_p = jax.vjp(lambda a, bw, t: phi(a, bw, t, i), c, w, pinv)[1](mu)
        return (mu0, g + g_p), mu

    mu_end = jnp.concatenate([costate[3 * n + 1 : 5 * n + 1], jnp.zeros(4 * n, dt)])
    (_, g_p), mus = jax.lax.scan(backward, (mu_end, jnp.zeros((n, n), dt)), (cs, stages), reverse=True)

    def stage_hessian(c, dc, mu, i):
        # D_i^T grad^2 (mu_{i+1}^T Phi_i)(z_i) D_i, forward over reverse along the tangents D_i
        def pull(c_, w_, p_):
            return jax.vjp(lambda a, bw, t: phi(a, bw, t, i), c_, w_, p_)[1](mu)

        hc, hw, hp = jax.vmap(lambda a, bw, t: jax.jvp(pull, (c, w, pinv), (a, bw, t))[1])(dc, eye_w, t_p)
        return dc @ hc.T + hw.T + jnp.einsum("wij,tij->wt", t_p, hp)

    h = jnp.sum(jax.vmap(stage_hessian)(cs, dcs, mus, stages), axis=0)
    s_kl = jnp.einsum("ij,ia,abl,bjk->kl", g_p, pinv, dmass, b)
    ghat = pinv.T @ g_p @ pinv.T
    r = jax.jacfwd(jax.jacfwd(lambda q: jnp.sum(ghat * mass_of(q))))(q0)
    h = h + e.T @ (s_kl + s_kl.T - r) @ e
    return 0.5 * (h + h.T)


def _link_map(p: FlexParams, s, n: int):
    """((q_l, qd_l) [2n], u [n]) at node state s: the link-side position and velocity
    (physical) and the joint springs' and dampers' torque u = K delta + D delta' (physical rate)."""
    q, qp, _, te, delta, ddelta = _split(s, n)
    c = p.compliance
    return jnp.concatenate([q - delta, (qp - ddelta) / te]), c.stiffness * delta + c.damping * ddelta / te


def link_state(p: FlexParams, s, n: int):
    """(q_l, qd_l, qdd_l) [n] physical link-side motion at a node state s: qdd_l solves
    M(q_l) qdd_l + h(q_l, qd_l) = u (``_link_map``)."""
    ab, u = _link_map(p, s, n)
    q_l, qd_l = ab[:n], ab[n:]
    mass, bias = mass_and_bias(p.robot, p.cups, q_l, qd_l)
    return q_l, qd_l, jnp.linalg.solve(mass, u - bias)


def _margins_of_wrenches(p: FlexParams, wrench):
    """[4k] lift, slip, tip, twist margins of the cup wrenches [6k] (flattened [k, 6])."""
    m = contact_margins(wrench.reshape(-1, 6), p.cups, slip_twist_coupling=p.coupling)
    return jnp.concatenate([m.lift, m.slip, m.tip, m.twist])


def _inverse_dynamics_outputs(p: FlexParams, pv, n: int):
    """Y = [tau [n], cup wrenches [6k]] of the link-side motion pv = (q_l, qd_l, qdd_l) [3n]."""
    tau, wrench = rnea_with_cups(p.robot, p.cups, pv[:n], pv[n : 2 * n], pv[2 * n :])
    return jnp.concatenate([tau, wrench.reshape(-1)])


def cup_rows(p: FlexParams, s, n: int):
    """[4k] lift, slip, tip, twist margins of the link-side tray motion at node state s."""
    q_l, qd_l, qdd_l = link_state(p, s, n)
    _, wrench = rnea_with_cups(p.robot, p.cups, q_l, qd_l, qdd_l)
    return _margins_of_wrenches(p, wrench.reshape(-1))


RESIDUAL_FLOOR = 0.1
"""The residual row's smoothing, as a fraction of ``residual_acc_max``: each mode's term is
sqrt(a_i^2 + e^2), a_i its acceleration amplitude and e = RESIDUAL_FLOOR residual_acc_max / n,
so the row is stricter than the bound by at most that fraction. The bare sum of amplitudes has
a kink wherever a mode's amplitude vanishes: on the paper arm at N = 150 its Newton steps
stalled (200 iterations, KKT about 1); with 0.02 the solve converges in 154 iterations, with
0.1 in 101, to the same t_e within 2e-7 (docs/benchmarks.md)."""


def _mode_accelerations(p: FlexParams, s, n: int):
    """[n] each mode's largest linear acceleration of the cups after the stop (m/s^2) squared,
    from the deflection at node state s."""
    te, delta, ddelta = s[3 * n], s[3 * n + 1 : 4 * n + 1], s[4 * n + 1 : 5 * n + 1]
    eta = p.modal @ (delta - p.delta_goal)
    eta_d = p.modal @ (ddelta / te)
    g = p.gain * p.omega**2
    return (g * eta) ** 2 + (g * eta_d / p.omega) ** 2


def residual_acceleration(p: FlexParams, s, n: int):
    """[] bound on the cups' linear acceleration amplitude after the stop (m/s^2), from the
    deflection at node state s (meaningful at the goal node, where the motors stop)."""
    return jnp.sum(jnp.sqrt(_mode_accelerations(p, s, n) + 1e-18))


def _goal_row(p: FlexParams, s, n: int):
    """[1] the normalised residual-vibration row at the goal node (-1 elsewhere): the smoothed
    bound (``RESIDUAL_FLOOR``) over ``residual_acc_max``."""
    at_goal = s[5 * n + 1] > 1.0 - 0.5 / p.n_intervals
    limit = p.compliance.residual_acc_max
    bound = jnp.sum(jnp.sqrt(_mode_accelerations(p, s, n) + (RESIDUAL_FLOOR * limit / n) ** 2))
    return jnp.where(at_goal, bound / limit - 1.0, -1.0)[None]


def node_rows(s, p: FlexParams):
    """Normalised node rows (<= 0): link-side cup conditions, and the residual vibration at the
    goal node (-1 elsewhere)."""
    n = (s.shape[0] - 2) // 5
    return jnp.concatenate([cup_rows(p, s, n), _goal_row(p, s, n)])


def node_derivatives(s, z, p: FlexParams):
    """(g, dg/ds, Hessian of z^T g) of ``node_rows`` at node state s [5n + 2] for duals z [4k + 1]
    (``solver.dynamics.Nonlinear.node_derivatives``), from the structure of the cup rows
    g = m(W(x)) in the link-side motion x = (q_l, qd_l, qdd_l) [3n] (``link_state``): a and b =
    (q_l, qd_l) are explicit in s, qdd_l is implicit, tau(x) = u(s) (Newton-Euler torques equal
    the springs' and dampers', ``_link_map``), and the outputs Y = [tau, W] of the inverse
    dynamics are affine in qdd_l. With wbar = dm/dW^T z, lambda = M^-1 W_qdd^T wbar (the
    multiplier of tau(x) = u, ybar = [-lambda, wbar]) and X = dx/ds (dqdd_l/ds = M^-1 (du/ds -
    tau_ab d(a, b)/ds)), the Hessian is

        X^T (J_W^T H_m J_W + H_x) X + grad^2_s (g_ab^T (a, b)(s) + lambda^T u(s)),

    H_m the Hessian of z^T m in W, H_x that of ybar^T Y in x (``newton_euler.weighted_hessian``:
    central differences of the exact gradient along q and qd, its (qdd, qdd) block zero),
    g_ab = J_Y^T ybar in (a, b).
    The inverse dynamics is differentiated once forward (3n tangents) and once to second order
    (2n), where autodiff of ``node_rows`` takes 5n + 2 forward-over-reverse tangents through
    the mass matrix, its solve and the inverse dynamics. The residual row by autodiff (no
    dynamics in it). Equal to that autodiff to round-off (tests/test_compliance.py)."""
    n = (s.shape[0] - 2) // 5
    k4 = z.shape[0] - 1
    z_cup, z_goal = z[:k4], z[k4:]
    link = lambda x: _link_map(p, x, n)  # noqa: E731
    ab, u = link(s)
    d_ab, d_u = jax.jacfwd(link)(s)  # [2n, ns], [n, ns]
    mass, bias = mass_and_bias(p.robot, p.cups, ab[:n], ab[n:])
    xv = jnp.concatenate([ab, jnp.linalg.solve(mass, u - bias)])
    y_fun = lambda x: _inverse_dynamics_outputs(p, x, n)  # noqa: E731
    y, y_lin = jax.linearize(y_fun, xv)
    j_y = jax.vmap(y_lin, out_axes=1)(jnp.eye(3 * n, dtype=s.dtype))  # [n + 6k, 3n], forward mode only
    j_tau, j_w = j_y[:n], j_y[n:]
    xmat = jnp.concatenate([d_ab, jnp.linalg.solve(mass, d_u - j_tau[:, : 2 * n] @ d_ab)])  # dx/ds [3n, ns]
    margins = lambda w: _margins_of_wrenches(p, w)  # noqa: E731
    c_cup, j_m = margins(y[n:]), jax.jacfwd(margins)(y[n:])
    h_m = jax.hessian(lambda w: jnp.dot(z_cup, margins(w)))(y[n:])
    wbar = j_m.T @ z_cup
    lam = jnp.linalg.solve(mass.T, j_w[:, 2 * n :].T @ wbar)
    ybar = jnp.concatenate([-lam, wbar])
    g_ab = j_y[:, : 2 * n].T @ ybar
    h_x = j_w.T @ h_m @ j_w + weighted_hessian(y_fun, xv, ybar, n)
    explicit = lambda x: (lambda ab_, u_: jnp.dot(g_ab, ab_) + jnp.dot(lam, u_))(*link(x))  # noqa: E731
    h = xmat.T @ h_x @ xmat + jax.hessian(explicit)(s)
    goal = lambda x: _goal_row(p, x, n)  # noqa: E731
    h_goal = jax.hessian(lambda x: jnp.dot(z_goal, goal(x)))(s)
    c = jnp.concatenate([c_cup, goal(s)])
    j = jnp.concatenate([j_m @ j_w @ xmat, jax.jacfwd(goal)(s)])
    return c, j, 0.5 * (h + h.T) + h_goal


def node_row_names(cup_names) -> list[str]:
    """Names of ``node_rows``."""
    return [f"link_{g}:{c}" for g in ("lift", "slip", "tip", "twist") for c in cup_names] + ["residual_acc"]


def static_deflection(robot: Robot, cups: Cup | None, stiffness, q_m, iterations: int = 8) -> np.ndarray:
    """[n] the deflection at rest with the motors at q_m: K delta = G(q_m - delta) (fixed point)."""
    q_m = jnp.asarray(q_m)
    delta = jnp.zeros_like(q_m)
    zero = jnp.zeros_like(q_m)
    for _ in range(iterations):
        delta = bias_torques(robot, cups, q_m - delta, zero) / stiffness
    return np.asarray(delta)


def _cup_points(robot: Robot, cups: Cup, q):
    pose = tray_pose(robot, q)
    com = jnp.concatenate([cups.position, cups.com_height[:, None]], axis=-1)
    return pose.pos[None, :] + com @ pose.rot.T


def modes(robot: Robot, cups: Cup, stiffness, q_l):
    """(modal [n, n] = Phi^T M, omega [n], gain [n]) of the undamped link oscillation about q_l."""
    import scipy.linalg

    mass = np.asarray(mass_matrix(robot, cups, jnp.asarray(q_l)))
    w2, phi = scipy.linalg.eigh(np.diag(np.asarray(stiffness, dtype=float)), mass)
    jac = np.asarray(jax.jacfwd(lambda q: _cup_points(robot, cups, q))(jnp.asarray(q_l)))  # [k, 3, n]
    gain = np.max(np.linalg.norm(np.einsum("kin,nm->kim", jac, phi), axis=1), axis=0) if cups.mass.shape[0] else np.zeros(len(w2))
    return phi.T @ mass, np.sqrt(w2), gain


def flex_params(scenario, compliance: Compliance) -> FlexParams:
    """The numbers of the compliant step for ``scenario`` (modes and static deflection at the goal)."""
    robot, cups = scenario.robot, scenario.cups
    delta_e = static_deflection(robot, cups, compliance.stiffness, scenario.qe)
    modal, omega, gain = modes(robot, cups, compliance.stiffness, np.asarray(scenario.qe) - delta_e)
    f = lambda x: jnp.asarray(x, dtype=jnp.float64)  # noqa: E731
    return FlexParams(robot=robot, cups=cups, compliance=compliance, n_intervals=f(float(scenario.N)),
                      coupling=f(scenario.slip_twist_coupling), modal=f(modal), omega=f(omega), gain=f(gain), delta_goal=f(delta_e))


def start_extra(scenario, compliance: Compliance) -> np.ndarray:
    """[2n + 1] the extra states at the start: the static deflection at q0, at rest, clock 0."""
    n = scenario.robot.n_joints
    d0 = static_deflection(scenario.robot, scenario.cups, compliance.stiffness, scenario.q0)
    return np.concatenate([d0, np.zeros(n + 1)])


def compliant_dynamics(scenario, compliance: Compliance | None = None):
    """The ``solver.dynamics.Nonlinear`` of the flexible joints of ``scenario`` (its
    ``compliance`` table unless given)."""
    compliance = compliance if compliance is not None else scenario.compliance
    n = scenario.robot.n_joints
    if compliance.substeps is None:
        raise field_error("compliance.substeps", None, "an integer in [1, 64] (solver.compliant.compliant_problem chooses one)")
    return Nonlinear(step=step, params=flex_params(scenario, compliance), n_extra=2 * n + 1,
                     start_extra=jnp.asarray(start_extra(scenario, compliance)), node_rows=node_rows, node_derivatives=node_derivatives, step_curvature=step_curvature,
                     row_names=tuple(node_row_names(scenario.cup_names)))


def natural_frequencies(scenario, compliance: Compliance, q_l=None) -> np.ndarray:
    """[n] natural frequencies (Hz) of the loaded arm's link oscillation about q_l (default q0)."""
    q_l = scenario.q0 if q_l is None else q_l
    return modes(scenario.robot, scenario.cups, compliance.stiffness, q_l)[1] / (2 * np.pi)
