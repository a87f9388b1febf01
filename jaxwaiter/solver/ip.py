"""Primal-dual interior-point multiple-shooting solver with a Riccati-structured Newton step.

The problem and the method, in the notation of the code (shapes as in ``jaxwaiter.problem``:
n joints, N intervals, m node rows; ns = 3n + 1 states, more with the extra states of a
``dynamics.Nonlinear`` after t_e)::

    s [N+1, ns]   node states (q, q', q'' in normalised time, t_e), s_0 fixed but for t_e
    v [N, n]      controls (normalised jerks)
    min  J(s, v) = t_e + (k / N) sum |v|^2 / t_e^5
    s.t. s_{k+1} = A s_k + B v_k                     (or f(s_k, v_k); eliminated by roll-out)
         c_node(s_k) <= 0      [N+1, m]   slacks w_n = -c_node, duals z_n >= 0
         c_int(s_k, v_k) <= 0  [N, 2n]    slacks w_i = -c_int,  duals z_i >= 0 (jerk rows)
         r(s_N) = 0            [3n]       terminal residual: multiplier lam_T, penalty rho_T

    barrier merit  phi_mu = J - mu sum log(w) + lam_T^T r + rho_T/2 |r|^2
    Newton model   H = grad^2 J + sum z_j grad^2 c_j + J_c^T diag(z / w) J_c + rho_T J_r^T J_r   (per stage)
                   g = grad J + J_c^T (mu / w) + J_r^T (lam_T + rho_T r)
    complementarity  w z = mu, linearised:  dz = (mu - r_c) / w - z + (z / w) J_c d

The shooting dynamics are linear (normalised time), so every iterate stays on them (roll-out
from the fixed start). The inequality rows have two forms (``ip.slacks``):

- slack form (the default for the problem's own dynamics, Ipopt's): slack variables w > 0 with
  residual r = c + w (0 at a solution); the iterates may leave the rows' interior, the slacks
  stay inside theirs. The Newton model keeps the form above with the barrier gradient
  J^T (mu / w + (z / w) r), the slacks step by dw = -(r + J_c d), and dz = mu / w - z + (z / w)
  (r + J_c d). A trial is accepted by a filter on the barrier objective phi_mu (the merit above
  with log w) and the residual theta = sum |r| (Waechter and Biegler 2006): it must lower one
  of the two against the iterate and against every filter entry, or, where theta is already
  small and the step promises enough decrease of phi_mu, satisfy Armijo's condition on it.
  After a step the slacks are raised to -c where smaller (r >= 0, both measures fall).
- strictly feasible form: w = -c, every iterate strictly inside every row (the default
  initial guess holds every constraint with a margin), Armijo's condition on phi_mu, and a
  trial keeps every exact slack above 1 % of its value.

General differentiable stage dynamics (``dynamics.Nonlinear``, with extra states) are
linearised per interval and rolled out through in the line search, so the iterates stay on
them too (strictly feasible form by default).

One iteration (``ip_iteration``), the steps in order, each a function of this module:

1. ``linearise``: per node and interval, by autodiff, the constraint values c, Jacobians J_c
   and (``hessian = 'exact'``) the Hessian of z^T c; the dynamics' Jacobians and the
   stationarity of the Lagrangian (for ``Nonlinear`` from the costates, whose weighted
   curvature of f joins the interval Hessians);
2. ``optimality``: the stopping test (violation <= tol_feas, max(stationarity, max z w) <=
   tol_kkt, duality gap sum z w <= tol_kkt max(1, t_e)); a converged iterate takes no step;
3. ``barrier_update``: Ipopt's monotone rule: once the barrier problem's error is below
   kappa_eps mu, mu <- max(mu_min, min(kappa_mu mu, mu^theta_mu)), and the terminal multiplier
   takes its AL update lam_T <- lam_T + rho_T r;
4. ``quadratic_model``: the model (H, g) above at the iterate (t_e a constant state);
5. ``damped_step``: the Levenberg-Marquardt damping, raised x10 until the line search accepts:
   a. ``newton_direction``: the Riccati factorization of the damped model and its
      back-substitution (``riccati.py``);
   b. ``corrector`` (``ip.corrector``): a second back-substitution on the same factorization
      with Mehrotra's correction -dw dz of the linearised complementarity, kept where it is
      still a descent direction;
   c. ``line_search``: backtracking, halving from the longest step that keeps the slacks above
      1 % of theirs (slack form) or the linearised slacks above 5 % (``ip.tau_linear``): the
      filter (slack form) or Armijo's condition with every exact slack above 1 % of its value;
6. the updates: ``update_primal`` (states rolled out from the fixed start, or through f),
   ``update_duals`` (z + alpha_z dz, fraction to the boundary, with the corrector's term, and
   Ipopt's safeguard z in [mu / (kappa w), kappa mu / w]) and ``update_damping``;
7. ``next_state``: the status (CONVERGED, NAN, or on) and the best feasible evaluated iterate;
   the filter is emptied when the barrier parameter falls.

The iterate is the augmented Lagrangian's ``SolverState`` (``lam`` = the duals z and the
terminal multiplier, ``rho`` = rho_T, ``outer`` = ``inner_total`` = iterations), so the
post-processing, the polish, the sensitivities and the warm start are shared; the loop carries
it with mu and the best iterate as ``IPCarry``.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ..dynamics.newton_euler import weighted_hessian
from ..problem import (
    control_scale,
    integrator_matrices,
    interval_constraints,
    joint_physical,
    n_dof,
    newton_euler_rows,
    node_constraints,
    node_constraints_from,
    objective,
    smoothing_residual,
    start_state,
    terminal_residual,
    torques_and_wrenches,
)
from ..scenario.scenario import Scenario
from . import dynamics as stage_dynamics
from . import row_derivatives
from .integrator import rollout
from .kkt import constraints, defects, scaled_stationarity, violation
from .options import SolverOptions
from .riccati import QuadraticModel
from .riccati_parallel import riccati_functions
from .row_derivatives import value_jacobian_hessian
from .status import Status
from .types import Constraints, Multipliers, SolverState

FILTER_SIZE = 32
"""Entries of the slack form's filter (the oldest replaced first)."""
FILTER_GAMMA_THETA = 1e-5
"""A trial is acceptable to the filter with its residual below 1 - this of an entry's ..."""
FILTER_GAMMA_PHI = 1e-8
"""... or its barrier objective below an entry's less this times the entry's residual."""
FILTER_THETA_MAX = 1e2
"""Trials whose residual exceeds this times max(1, the start's residual) are rejected."""
FILTER_THETA_MIN = 1e-4
"""Below this times max(1, the start's residual), a step that promises enough decrease of the
barrier objective must deliver it (Armijo), and leaves no filter entry."""
VIOLATION_CAP = 1e-2
"""The slack form's trials violate no row by more than this (normalised units), or by more than
the iterate does."""
SWITCH_S_THETA, SWITCH_S_PHI, SWITCH_DELTA = 1.1, 2.3, 1.0
"""The switching condition: alpha (-slope)^s_phi > delta theta^s_theta alpha^s_phi."""
DAMPING_DECREASE = 3.0
"""The damping of the next iteration after a step accepted at its first damping: this much lower."""
FRACTION_TO_BOUNDARY = 0.99
"""A step keeps every slack -c and every dual z above 1 - this of its value."""
KAPPA_SIGMA = 1e10
"""Ipopt's safeguard of the duals: z in [mu / (kappa w), kappa mu / w]."""


class _Derivs(NamedTuple):
    c_node: Any  # [N+1, m]
    j_node: Any  # [N+1, m, ns]
    h_node: Any  # [N+1, ns, ns] Hessian of z^T c (zeros for Gauss-Newton)
    c_int: Any  # [N, 2n]
    j_int: Any  # [N, 2n, ns+n]
    h_int: Any  # [N, ns+n, ns+n] Hessian of the smoothing term + z^T c
    g_obj_int: Any  # [N, ns+n] gradient of the smoothing term


def node_derivatives(scen: Scenario, x, z):
    """(c, J, Hessian of z^T c) of the node constraints at node state x [ns], exploiting that
    the torques and cup wrenches Y = [tau, wrench] are linear in qdd (Newton-Euler: M(q) qdd +
    h(q, qd); friction depends on qd only): the Hessian of ybar^T Y in p = (q, qd, qdd) has zero
    (qd, qdd) and (qdd, qdd) blocks, so it needs derivatives along q and qd only (central
    differences of the exact gradient, ``newton_euler.weighted_hessian``), and the cheap rest
    (limits, contact margins) is differentiated separately. The chain rule through p(x) = (q, q' / t_e, q'' / t_e^2):

        grad^2 (z^T c) = T^T H_u T + P^T H_p P + grad^2 (g_p^T p(x)),   T = [I; J_Y P]

    (H_u: Hessian of the cheap rows in (x, Y); P = dp/dx; g_p = J_Y^T ybar). Point to point
    only; equal to ``row_derivatives.value_jacobian_hessian`` on ``node_constraints`` (tests/test_ip.py)."""
    d = _node_first_order(scen, x, z)
    h = d.h + row_derivatives.output_curvature(lambda pp: _newton_euler_outputs(scen, pp), d, scen.robot.n_joints)
    return d.c, d.j, 0.5 * (h + h.T)


def _node_first_order(scen: Scenario, x, z) -> row_derivatives.FirstOrder:
    """``node_derivatives`` without the Newton-Euler curvature P^T H_p P
    (``row_derivatives.first_order``: the cheap rows read x itself and Y = [tau, wrench])."""
    n, k = scen.robot.n_joints, scen.n_cups
    ns = x.shape[0]

    def rows(u):
        ph = joint_physical(scen, u[:ns])
        return node_constraints_from(scen, ph, u[ns : ns + n], u[ns + n :].reshape(k, 6))

    return row_derivatives.first_order(rows, lambda pp: _newton_euler_outputs(scen, pp), x, z, np.arange(ns), n)


def _newton_euler_outputs(scen: Scenario, p):
    """Y = [tau, wrench] [n + 6k] at p = (q, qd, qdd)."""
    n = scen.robot.n_joints
    tau, wrench = torques_and_wrenches(scen, p[:n], p[n : 2 * n], p[2 * n :])
    return jnp.concatenate([tau, wrench.reshape(-1)])


def _newton_euler_hessian(scen: Scenario, p, ybar):
    """H_p [3n, 3n]: the Hessian of ybar^T Y in p = (q, qd, qdd), from differences of the exact
    gradient along q and qd (Y is linear in qdd; ``newton_euler.weighted_hessian``)."""
    return weighted_hessian(lambda pp: _newton_euler_outputs(scen, pp), p, ybar, scen.robot.n_joints)


def node_derivatives_batch(scen: Scenario, s, z, hessian_nodes: float = 1.0):
    """``node_derivatives`` at every node (s [N+1, ns], z [N+1, m]); the Newton-Euler curvature
    (the costly part) only at the ceil(hessian_nodes (N + 1)) nodes with the largest duals of the
    torque and cup rows (the other nodes' duals are small, and so is their curvature: an
    inexact Newton step, while the stopping test stays exact)."""
    n_all = s.shape[0]
    n_hess = min(n_all, int(np.ceil(hessian_nodes * n_all)))
    if n_hess >= n_all:
        return jax.vmap(lambda x, zz: node_derivatives(scen, x, zz))(s, z)
    c, j, h, p, ybar, pmat = jax.vmap(lambda x, zz: _node_first_order(scen, x, zz))(s, z)
    _, idx = jax.lax.top_k(jnp.sum(z[:, newton_euler_rows(scen)], axis=1), n_hess)
    h_p = jax.vmap(lambda pp, yy: _newton_euler_hessian(scen, pp, yy))(p[idx], ybar[idx])
    h = h.at[idx].add(jnp.einsum("kai,kab,kbj->kij", pmat[idx], h_p, pmat[idx]))
    return c, j, 0.5 * (h + jnp.swapaxes(h, 1, 2))


def structured_node_curvature(scen: Scenario) -> bool:
    """Whether the node rows' curvature comes from their structure (``node_derivatives_batch``:
    point to point with several joints), the case where ``ip.hessian_nodes`` selects nodes."""
    return not scen.path_following and scen.robot.n_joints > 1


def _derivatives(scen: Scenario, s, v, z_node, z_int, exact: bool, hessian_nodes: float = 1.0, dyn=None, extra_curvature: bool = True) -> _Derivs:
    n = n_dof(scen)
    ns = s.shape[1]  # 3n + 1, and the extra states of a ``dynamics.Nonlinear``
    m_extra = _n_extra_node_rows(dyn, s)
    if m_extra:
        z_node, z_extra = z_node[:, :-m_extra], z_node[:, -m_extra:]
    # the problem's node rows read the joint part (q, q', q'', t_e) only: differentiate in it,
    # and pad with the zero derivatives in the extra states of a ``dynamics.Nonlinear``
    s_joint = s[:, : 3 * n + 1]
    if exact and structured_node_curvature(scen):
        c_n, j_n, h_n = node_derivatives_batch(scen, s_joint, z_node, hessian_nodes)
    else:
        c_n, j_n, h_n = jax.vmap(lambda x, z: value_jacobian_hessian(lambda y: node_constraints(scen, y), x, z, exact))(s_joint, z_node)
    if ns > 3 * n + 1:
        pad = ns - 3 * n - 1
        j_n, h_n = jnp.pad(j_n, ((0, 0), (0, 0), (0, pad))), jnp.pad(h_n, ((0, 0), (0, pad), (0, pad)))
    if m_extra:
        if exact and extra_curvature and dyn.node_derivatives is not None:
            c_e, j_e, h_e = jax.vmap(lambda x, z: dyn.node_derivatives(x, z, dyn.params))(s, z_extra)
        else:
            c_e, j_e, h_e = jax.vmap(lambda x, z: value_jacobian_hessian(lambda y: dyn.node_rows(y, dyn.params), x, z, exact and extra_curvature))(s, z_extra)
        c_n, j_n, h_n = jnp.concatenate([c_n, c_e], axis=1), jnp.concatenate([j_n, j_e], axis=1), h_n + h_e

    # the jerk rows and the smoothing term of an interval depend on (t_e, v) only: differentiate
    # in those n + 1 variables and scatter into [ns + n] (a quarter of the tangents)
    sub = np.array([3 * n, *range(ns, ns + n)])

    def int_one(xu, z):
        def full(y):
            return xu.at[sub].set(y)

        def cfun(y):
            xf = full(y)
            return interval_constraints(scen, xf[:ns], xf[ns:])

        def obj(y):
            xf = full(y)
            r = smoothing_residual(scen, xf[:ns], xf[ns:])
            return jnp.sum(r * r)

        y = xu[sub]
        c, jac_y, hz = value_jacobian_hessian(cfun, y, z, True)  # cheap: always exact
        jac = jnp.zeros((c.shape[0], xu.shape[0]), xu.dtype).at[:, sub].set(jac_y)
        g_obj = jnp.zeros_like(xu).at[sub].set(jax.grad(obj)(y))
        h = jnp.zeros((xu.shape[0], xu.shape[0]), xu.dtype).at[np.ix_(sub, sub)].set(hz + jax.hessian(obj)(y))
        return c, jac, h, g_obj

    xu = jnp.concatenate([s[:-1], v], axis=1)
    c_i, j_i, h_i, g_i = jax.vmap(int_one)(xu, z_int)
    return _Derivs(c_n, j_n, h_n, c_i, j_i, h_i, g_i)


def _n_extra_node_rows(dyn, s) -> int:
    """Number of node rows of the extra states of ``dyn`` (0 for the problem's own dynamics)."""
    return jax.eval_shape(lambda: stage_dynamics.extra_node_rows(dyn, s)).shape[1]


def stage_constraints(scen: Scenario, s, v, dyn=None) -> Constraints:
    """All constraint values of the iterate: the problem's (``kkt.constraints``), with the node
    rows and terminal conditions of the extra states of ``dyn`` appended."""
    c = constraints(scen, s, v)
    if stage_dynamics.is_linear(dyn):
        return c
    return Constraints(jnp.concatenate([c.node, stage_dynamics.extra_node_rows(dyn, s)], axis=1), c.interval,
                       jnp.concatenate([c.terminal, stage_dynamics.extra_terminal_rows(dyn, s[-1])]))


def stage_terminal(scen: Scenario, s_n, dyn=None):
    """The terminal residual, with the extra states' terminal conditions of ``dyn`` appended."""
    r = terminal_residual(scen, s_n)
    return r if stage_dynamics.is_linear(dyn) else jnp.concatenate([r, stage_dynamics.extra_terminal_rows(dyn, s_n)])


def _model(scen: Scenario, s, d: _Derivs, z_node, z_int, lam_t, rho_t, mu, dyn=None, slacks=None) -> QuadraticModel:
    """Quadratic model of the barrier merit (primal-dual Hessian, barrier gradient). ``slacks``:
    None (the slacks are -c) or (w_n, w_i, r_n, r_i), the slack variables and the rows' residuals
    r = c + w: the barrier gradient J^T (mu / w) becomes J^T (mu / w + (z / w) r)."""
    n = n_dof(scen)
    ns = s.shape[1]
    w_n, w_i = (-d.c_node, -d.c_int) if slacks is None else slacks[:2]
    sig_n, sig_i = z_node / w_n, z_int / w_i
    h_n = d.h_node + jnp.einsum("kmi,km,kmj->kij", d.j_node, sig_n, d.j_node)
    h_i = d.h_int + jnp.einsum("kmi,km,kmj->kij", d.j_int, sig_i, d.j_int)
    if slacks is None:
        g_s, g_v = _pull_back(d, mu / w_n, mu / w_i)
    else:
        g_s, g_v = _pull_back(d, mu / w_n + sig_n * slacks[2], mu / w_i + sig_i * slacks[3])
    rt = stage_terminal(scen, s[-1], dyn)
    jt = jax.jacfwd(lambda y: stage_terminal(scen, y, dyn))(s[-1])
    h_t, g_t = rho_t * jt.T @ jt, jt.T @ (lam_t + rho_t * rt)
    h_ss = h_n.at[:-1].add(h_i[:, :ns, :ns]).at[-1].add(h_t)
    g_s = g_s.at[:-1].add(d.g_obj_int[:, :ns]).at[-1].add(g_t)
    g_s = g_s.at[0, 3 * n].add(1.0)  # the objective's t_e
    return QuadraticModel(h_ss, h_i[:, :ns, ns:], h_i[:, ns:, ns:], g_s, g_v + d.g_obj_int[:, ns:])


def barrier_merit(scen: Scenario, s, v, lam_t, rho_t, mu, w_ref_node=None, w_ref_int=None, dyn=None):
    """J - mu sum log(-c) + lam_T^T r + rho_T/2 |r|^2; inf outside the interior, or where a slack
    fell below 1 - FRACTION_TO_BOUNDARY of its reference value (``dyn``: the extra states'
    rows, ``stage_constraints``). Returns (merit, constraints)."""
    c = stage_constraints(scen, s, v, dyn)
    return _merit_of(scen, s, v, c, lam_t, rho_t, mu, w_ref_node, w_ref_int), c


def _merit_of(scen: Scenario, s, v, c: Constraints, lam_t, rho_t, mu, w_ref_node=None, w_ref_int=None):
    """``barrier_merit`` from constraint values already computed."""
    val = objective(scen, s, v)
    w_n, w_i = -c.node, -c.interval
    ok = jnp.all(w_n > 0.0) & jnp.all(w_i > 0.0)
    if w_ref_node is not None:
        floor = 1.0 - FRACTION_TO_BOUNDARY
        ok = ok & jnp.all(w_n >= floor * w_ref_node) & jnp.all(w_i >= floor * w_ref_int)
    safe_n, safe_i = jnp.where(w_n > 0.0, w_n, 1.0), jnp.where(w_i > 0.0, w_i, 1.0)
    val = val - mu * (jnp.sum(jnp.log(safe_n)) + jnp.sum(jnp.log(safe_i)))
    val = val + jnp.sum(lam_t * c.terminal) + 0.5 * rho_t * jnp.sum(c.terminal * c.terminal)
    return jnp.where(ok & jnp.isfinite(val), val, jnp.inf)


def _slack_measures(scen: Scenario, s, v, c: Constraints, w_n, w_i, lam_t, rho_t, mu):
    """The slack form's two measures of an iterate: the barrier objective phi = J - mu sum log(w)
    + lam_T^T r + rho_T/2 |r|^2 (inf where a slack is not positive) and the rows' residual
    theta = sum |c + w|."""
    ok = jnp.all(w_n > 0.0) & jnp.all(w_i > 0.0)
    safe_n, safe_i = jnp.where(w_n > 0.0, w_n, 1.0), jnp.where(w_i > 0.0, w_i, 1.0)
    val = objective(scen, s, v) - mu * (jnp.sum(jnp.log(safe_n)) + jnp.sum(jnp.log(safe_i)))
    val = val + jnp.sum(lam_t * c.terminal) + 0.5 * rho_t * jnp.sum(c.terminal * c.terminal)
    theta = _residual(c, w_n, w_i)
    return jnp.where(ok & jnp.isfinite(val), val, jnp.inf), jnp.where(jnp.isfinite(theta), theta, jnp.inf)


def _residual(c: Constraints, w_n, w_i):
    """theta = sum |c + w|: the rows' residual against their slacks (0 where w = -c)."""
    return jnp.sum(jnp.abs(c.node + w_n)) + jnp.sum(jnp.abs(c.interval + w_i))


class Filter(NamedTuple):
    """The slack form's filter (Waechter and Biegler 2006): pairs (theta, phi) that a trial must
    not be dominated by; emptied when the barrier parameter falls."""

    theta: Any  # [FILTER_SIZE] residuals (inf: an empty entry)
    phi: Any  # [FILTER_SIZE] barrier objectives
    count: Any  # [] int: entries added so far (the next goes to count % FILTER_SIZE)
    theta_max: Any  # [] the largest residual a trial may have
    theta_min: Any  # [] the residual below which Armijo steps are taken


def _empty_filter(theta_max, theta_min, dtype) -> Filter:
    return Filter(jnp.full((FILTER_SIZE,), jnp.inf, dtype), jnp.full((FILTER_SIZE,), jnp.inf, dtype),
                  jnp.zeros((), jnp.int32), theta_max, theta_min)


def _filter_add(f: Filter, theta, phi) -> Filter:
    k = f.count % FILTER_SIZE
    return f._replace(theta=f.theta.at[k].set((1.0 - FILTER_GAMMA_THETA) * theta),
                      phi=f.phi.at[k].set(phi - FILTER_GAMMA_PHI * theta), count=f.count + 1)


def _filter_accepts(f: Filter, theta, phi):
    """[] bool: (theta, phi) is not dominated by an entry and theta <= theta_max."""
    return (theta <= f.theta_max) & jnp.all((theta < f.theta) | (phi < f.phi))


def _reset_slacks(w, c):
    """Slacks no smaller than the rows' own slack -c: the residual c + w >= 0, and the merit
    falls (a larger log w, a smaller residual)."""
    return jnp.maximum(w, -c)


def _linear_change(d: _Derivs, ds, dv):
    """(J_node ds [N+1, m], J_int [ds; dv] [N, 2n]): the constraints' change predicted by
    their linearisation along the step (ds [N+1, ns], dv [N, n])."""
    xu = jnp.concatenate([ds[:-1], dv], axis=1)
    return jnp.einsum("kmi,ki->km", d.j_node, ds), jnp.einsum("kmi,ki->km", d.j_int, xu)


def _pull_back(d: _Derivs, y_node, y_int):
    """(g_s [N+1, ns], g_v [N, n]) = J^T y for weights y_node [N+1, m], y_int [N, 2n] of the
    node and interval rows: the transpose of ``_linear_change``."""
    ns = d.j_node.shape[2]
    g_i = jnp.einsum("kmi,km->ki", d.j_int, y_int)
    return jnp.einsum("kmi,km->ki", d.j_node, y_node).at[:-1].add(g_i[:, :ns]), g_i[:, ns:]


def _dual_direction(mu, w, z, dc, r=0.0):
    """dz from the linearised complementarity (w - dc)(z + dz) = mu - r (slack w = -c, dc = J d
    the linearised change of c, r Mehrotra's correction dw dz, 0 for the predictor)."""
    return (mu - r) / w - z + (z / w) * dc


def _max_step(x, dx, tau=FRACTION_TO_BOUNDARY):
    """Largest alpha in (0, 1] with x + alpha dx >= (1 - tau) x (x > 0)."""
    ratio = jnp.where(dx < 0.0, -tau * x / jnp.where(dx < 0.0, dx, -1.0), jnp.inf)
    return jnp.minimum(1.0, jnp.min(ratio))


def strictly_inside(c: Constraints):
    """[] bool: every inequality (node and interval rows) < 0, where the interior point can start."""
    return jnp.all(c.node < 0.0) & jnp.all(c.interval < 0.0)


def interior_start(scen: Scenario, s, v, n_grid: int = 24):
    """A strictly interior iterate near (s, v): unchanged where every constraint is < 0 (the
    default initial guess), else the same normalised path slowed down, t_e * (1 + f) for the
    smallest f on a grid from 1e-4 to 1 that puts every constraint below zero (a previous
    optimum, whose active constraints are 0). Joint-position rows do not move with t_e; where no
    factor works the start is returned as it is (``interior_point`` then reports INFEASIBLE)."""
    s, v, _ = interior_start_constraints(scen, s, v, n_grid)
    return s, v


def interior_start_constraints(scen: Scenario, s, v, n_grid: int = 24, dyn=None):
    """``interior_start`` and the constraints at the returned iterate, ``(s, v, Constraints)``.
    The factors are tried one after another (one evaluation for the default guess, a few for a
    previous optimum), so the compiled program holds a single copy of the constraints.
    ``dyn``: the stage dynamics; with ``dynamics.Nonlinear`` the slowed paths are roll-outs of
    the same controls through f (extra states included) and the rows are ``stage_constraints``."""
    n = n_dof(scen)
    y0 = start_state(scen)
    te = s[0, 3 * n]
    factors = jnp.concatenate([jnp.ones(1, s.dtype), 1.0 + jnp.geomspace(1e-4, 1.0, n_grid - 1).astype(s.dtype)])
    roll_k, rows_k = rollout, constraints
    if not stage_dynamics.is_linear(dyn):
        x0_extra = stage_dynamics.start_extra(dyn, s.dtype)

        def roll_k(y, te_k, v_, N_):
            return stage_dynamics.rollout(dyn, jnp.concatenate([y, jnp.reshape(te_k, (1,)), x0_extra]), v_)

        def rows_k(sc, s_, v_):
            return stage_constraints(sc, s_, v_, dyn)

    def cond(x):
        k, ok = x[0], x[3]
        return ~ok & (k < n_grid - 1)

    def body(x):
        k = x[0] + 1
        # k = 0 is the start as given (its own states, not a roll-out of them)
        s_k = jnp.where(k == 0, s, roll_k(y0, te * factors[k], v, scen.N))
        c_k = rows_k(scen, s_k, v)
        ok = strictly_inside(c_k)
        c_first = jax.tree_util.tree_map(lambda a_, b_: jnp.where(k == 0, a_, b_), c_k, x[4])
        return k, s_k, c_k, ok, c_first

    c_shape = jax.eval_shape(lambda: rows_k(scen, s, v))
    c_none = jax.tree_util.tree_map(lambda a_: jnp.zeros(a_.shape, a_.dtype), c_shape)
    x0 = (-jnp.ones((), jnp.int32), s, c_none, jnp.zeros((), bool), c_none)
    _, s_k, c_k, ok, c_first = jax.lax.while_loop(cond, body, x0)
    # where no factor works, the start as given
    pick = jax.tree_util.tree_map(lambda a_, b_: jnp.where(ok, a_, b_), (s_k, c_k), (s, c_first))
    return pick[0], v, pick[1]


def _print_step(alpha, alpha_first, tries, reg, jn, rn, ji, ri, wj, zj, m):
    print(f"         step alpha {float(alpha):.3e} (first trial {float(alpha_first):.3e})  damping tries {int(tries)}  reg {float(reg):.0e}"
          f"  node row {int(jn) % int(m)} at node {int(jn) // int(m)}: {float(rn):.2e} (w {float(wj):.1e} z {float(zj):.1e}); interval {int(ji)}: {float(ri):.2e}", flush=True)


def stationarity(scen: Scenario, s, d: _Derivs, z_node, z_int, lam_terminal):
    """Scaled stationarity of the Lagrangian J + z^T c + lam^T r with the dynamics eliminated,
    from the per-stage gradients and the adjoint of the (linear) roll-out: the quantity of
    ``kkt.kkt_residual`` without a second reverse pass through the dynamics."""
    n = n_dof(scen)
    ns = 3 * n + 1
    a, b = integrator_matrices(n, scen.N, dtype=s.dtype)
    g_s, g_v = _pull_back(d, z_node, z_int)
    g_v = g_v + d.g_obj_int[:, ns:]
    jt = jax.jacfwd(lambda y: terminal_residual(scen, y))(s[-1])
    g_s = g_s.at[:-1].add(d.g_obj_int[:, :ns]).at[-1].add(jt.T @ lam_terminal).at[0, 3 * n].add(1.0)

    def back(p_next, xs):
        gs_k, gv_k = xs
        return gs_k + a.T @ p_next, gv_k + b.T @ p_next

    p0, g_v = jax.lax.scan(back, g_s[-1], (g_s[:-1], g_v), reverse=True)
    return scaled_stationarity(scen, g_v, p0[3 * n], s[0, 3 * n])


def stage_costates(scen: Scenario, s, d: _Derivs, z_node, z_int, lam_terminal, a_k, b_k, dyn):
    """``stationarity`` for per-stage dynamics matrices a_k [N, ns, ns], b_k [N, ns, nv] (a
    linearised ``dynamics.Nonlinear`` step), and the costates: (stationarity, lambda [N, ns]),
    lambda_{k+1} = grad_{s_{k+1}} L + A_{k+1}^T lambda_{k+2} (lambda_N = grad_{s_N} L), the
    multipliers of the dynamics s_{k+1} = f(s_k, v_k) that weigh its curvature."""
    n = n_dof(scen)
    ns = s.shape[1]
    g_s, g_v = _pull_back(d, z_node, z_int)
    g_v = g_v + d.g_obj_int[:, ns:]
    jt = jax.jacfwd(lambda y: stage_terminal(scen, y, dyn))(s[-1])
    g_s = g_s.at[:-1].add(d.g_obj_int[:, :ns]).at[-1].add(jt.T @ lam_terminal).at[0, 3 * n].add(1.0)

    def back(p_next, xs):
        gs_k, gv_k, a, b = xs
        return gs_k + a.T @ p_next, (gv_k + b.T @ p_next, p_next)

    p0, (g_v, lam_next) = jax.lax.scan(back, g_s[-1], (g_s[:-1], g_v, a_k, b_k), reverse=True)
    return scaled_stationarity(scen, g_v, p0[3 * n], s[0, 3 * n]), lam_next


class Slacks(NamedTuple):
    """Slack variables w > 0 of the inequality rows, c + w = 0 at a solution (``ip.slacks``)."""

    node: Any  # [N+1, m]
    interval: Any  # [N, 2n]


class IPCarry(NamedTuple):
    """The interior-point loop state: the iterate ``st``, the barrier parameter ``mu``, the
    best feasible evaluated iterate ``best`` (lowest KKT residual), the slacks ``w`` (-c of the
    iterate unless ``ip.slacks``) and the slack form's filter ``filt``."""

    st: SolverState
    mu: Any
    best: SolverState
    w: Slacks
    filt: Filter


def interior_point(scen: Scenario, s0, v0, lam0: Multipliers, rho0, opts: SolverOptions, c0: Constraints | None = None,
                   dyn=None) -> SolverState:
    """The interior-point loop from the strictly feasible iterate (s0, v0); ``lam0`` are
    starting duals (raised to mu / w where smaller) and ``rho0`` is ignored (rho_T is
    ``opts.ip.rho_terminal``); ``c0``: the constraints at (s0, v0) where already known
    (``interior_start_constraints``); ``dyn``: the stage dynamics (``dynamics.Linear``, the
    default, or ``dynamics.Nonlinear``: then s0 [N+1, ns] holds its extra states, consistent
    with f, and the multipliers its rows, ``stage_constraints``). One program: ``ip_start``,
    ``ip_iterations`` up to the iteration cap, ``ip_result``; a host loop may run
    ``ip_iterations`` in chunks instead (the same iterates)."""
    carry = ip_start(scen, s0, v0, lam0, rho0, opts, c0, dyn)
    return ip_result(ip_iterations(scen, carry, opts.ip.max_iterations, opts, dyn))


def ip_start(scen: Scenario, s0, v0, lam0: Multipliers, rho0, opts: SolverOptions, c0: Constraints | None = None,
             dyn=None) -> IPCarry:
    """The loop state before the first interior-point iteration (arguments of ``interior_point``)."""
    dtype = s0.dtype
    rho_t = jnp.asarray(opts.ip.rho_terminal, dtype)
    # a warm start (multipliers of a previous optimum) begins near the end of the barrier path
    warm = jnp.any(lam0.node > 0.0) | jnp.any(lam0.interval > 0.0)
    mu0 = jnp.where(warm, opts.ip.mu_warm, opts.ip.mu_init).astype(dtype)

    c0 = stage_constraints(scen, s0, v0, dyn) if c0 is None else c0
    w0n, w0i = jnp.maximum(-c0.node, 1e-12), jnp.maximum(-c0.interval, 1e-12)
    # duals: mu0 / w (on the central path) where none are given; a warm start keeps its own
    # (clipped to the band the dual update keeps them in): at a previous optimum the active
    # constraints have w ~ 1e-11, where mu0 / w = 1e4 would be far off the true multipliers
    def dual_start(lam, w):
        z_c = mu0 / w
        return jnp.where(lam > 0.0, jnp.clip(lam, z_c / KAPPA_SIGMA, KAPPA_SIGMA * z_c), z_c)

    z0 = Multipliers(dual_start(lam0.node, w0n), dual_start(lam0.interval, w0i), lam0.terminal)
    interior = strictly_inside(c0)
    st0 = SolverState(
        s=s0, v=v0, lam=z0, rho=rho_t, reg=jnp.asarray(opts.ip.reg_init, dtype),
        outer=jnp.zeros((), jnp.int32), inner_total=jnp.zeros((), jnp.int32),
        violation=violation(c0), kkt=jnp.asarray(jnp.inf, dtype),
        status=jnp.asarray(int(Status.MAX_ITERATIONS), jnp.int32),
        done=~interior, stall=jnp.zeros((), jnp.int32), still=jnp.zeros((), jnp.int32),
    )
    st0 = st0._replace(status=jnp.where(interior, st0.status, int(Status.INFEASIBLE)).astype(jnp.int32))
    scale = jnp.maximum(1.0, _residual(c0, w0n, w0i))
    filt = _empty_filter(FILTER_THETA_MAX * scale, FILTER_THETA_MIN * scale, dtype)
    return IPCarry(st0, mu0, st0, Slacks(w0n, w0i), filt)


class _Loop(NamedTuple):
    """What every iteration of one interior-point loop shares, built once outside the loop: the
    problem, the options, the stage dynamics and the constants of the Newton step."""

    scen: Scenario
    opts: SolverOptions
    dyn: Any  # the stage dynamics (None / ``dynamics.Linear`` or ``dynamics.Nonlinear``)
    n: int  # joints; t_e is state 3n
    linear: bool  # the problem's own triple integrator
    slacks: bool  # slack variables for the inequality rows (``ip.slacks``), else w = -c
    exact: bool  # exact Hessian (else Gauss-Newton)
    a: Any  # [ns, ns] the integrator's state matrix (linear dynamics)
    b: Any  # [ns, n] its control matrix
    y0: Any  # [3n] the fixed start (q, q', q'')
    x0_extra: Any  # [n_extra] the extra states' fixed start
    free_index: Any  # indices of the free start states (t_e) where extra states follow it, else None
    factorize: Any  # the Riccati factorization (``riccati_functions``)
    back_substitute: Any  # its back-substitution
    rho_t: Any  # [] rho_T, the penalty on the terminal residual
    mu_min: Any  # [] the smallest barrier parameter


class _Linearisation(NamedTuple):
    """The derivatives at the iterate and the optimality measures that come with them."""

    te: Any  # [] final time
    d: _Derivs  # values, Jacobians and curvature of the node and interval rows
    w_n: Any  # [N+1, m] slacks -c of the node rows
    w_i: Any  # [N, 2n] slacks of the interval rows
    r_t: Any  # terminal residual
    lam_eff: Any  # lam_T + rho_T r: the terminal multiplier of the stationarity
    r_n: Any  # [N+1, m] residuals c + w of the node rows (None unless ``ip.slacks``)
    r_i: Any  # [N, 2n] and of the interval rows
    a_k: Any  # dynamics' state Jacobians ([ns, ns] linear, [N, ns, ns] nonlinear)
    b_k: Any  # their control Jacobians
    dfc: Any  # [N, ns] defects of the nonlinear dynamics (None for the linear ones)
    stat: Any  # [] scaled stationarity


class _Optimality(NamedTuple):
    """The stopping test of the iterate."""

    viol: Any  # [] largest constraint violation (and defect)
    kkt: Any  # [] max(stationarity, largest z w)
    comp_mu: Any  # [] largest |z w - mu|: the barrier problem's complementarity error
    converged: Any  # [] bool


class _StepData(NamedTuple):
    """What the Newton direction, the corrector and the line search of one iteration read."""

    s: Any
    v: Any
    z: Multipliers
    lin: _Linearisation
    mu: Any  # [] the barrier parameter of this step (after the barrier update)
    lam_t: Any  # the terminal multiplier of this step
    model: QuadraticModel  # the barrier merit's quadratic model
    dfc: Any  # [N, ns] defects the step closes
    ds0_fixed: Any  # the step of the fixed start states
    scale_v: Any  # [n] the controls' scale of the damping
    c_here: Constraints  # constraints at the iterate
    m0: Any  # [] the merit at the iterate (slack form: its barrier objective phi)
    theta0: Any  # [] slack form: the rows' residual at the iterate (0 otherwise)
    viol0: Any  # [] the largest row of the iterate
    filt: Filter  # slack form: the filter of this step


class _Step(NamedTuple):
    """The outcome of the damped Newton step and its line search."""

    tries: Any  # [] int: damping values tried
    reg: Any  # [] the last damping tried
    accepted: Any  # [] bool: the line search accepted a step
    alpha: Any  # [] the step length taken (0 where none)
    alpha_first: Any  # [] the line search's first trial
    ds: Any  # [N+1, ns] state direction
    dv: Any  # [N, n] control direction
    c_new: Constraints  # constraints at the accepted trial (at the iterate where none)
    r_n: Any  # [N+1, m] the corrector's term dw dz of the node rows (0 where unused)
    r_i: Any  # [N, 2n] and of the interval rows
    w_n: Any  # [N+1, m] the slacks at the accepted trial (at the iterate where none)
    w_i: Any  # [N, 2n]
    filt: Filter  # the filter after the step


class _NewIterate(NamedTuple):
    """The iterate after the step (the same where none was taken)."""

    s: Any
    v: Any
    z_node: Any
    z_int: Any
    reg: Any  # [] the damping for the next iteration
    finite: Any  # [] bool: every number of the new iterate is finite
    stuck: Any  # [] bool: no step even at the largest damping
    w: Slacks  # the slacks of the new iterate
    filt: Filter  # the filter


def _loop(scen: Scenario, dtype, opts: SolverOptions, dyn) -> _Loop:
    """The shared data of the iterations (``_Loop``)."""
    n = n_dof(scen)
    linear = stage_dynamics.is_linear(dyn)
    a, b = integrator_matrices(n, scen.N, dtype=dtype)
    y0 = start_state(scen)
    x0_extra = stage_dynamics.start_extra(dyn, dtype)
    n_extra = x0_extra.shape[0]
    free_index = (3 * n,) if n_extra else None  # the extra states start fixed, after t_e
    exact = opts.hessian != "gauss_newton"
    ric = riccati_functions(opts.riccati)
    slacks = linear if opts.ip.slacks is None else bool(opts.ip.slacks)
    return _Loop(scen, opts, dyn, n, linear, slacks, exact, a, b, y0, x0_extra, free_index, ric.factorize, ric.back_substitute,
                 jnp.asarray(opts.ip.rho_terminal, dtype), jnp.asarray(opts.ip.mu_min, dtype))


def _trial(lp: _Loop, s, v, ds, dv, al):
    """The iterate at step length al: on the linearisation for the linear dynamics (exact),
    through f for ``Nonlinear`` (a roll-out from the fixed start with the trial final time)."""
    if lp.linear:
        return s + al * ds, v + al * dv
    v_new = v + al * dv
    n = lp.n
    x0 = jnp.concatenate([lp.y0, jnp.reshape(s[0, 3 * n] + al * ds[0, 3 * n], (1,)), lp.x0_extra])
    return stage_dynamics.rollout(lp.dyn, x0, v_new), v_new


def linearise(lp: _Loop, st: SolverState, w: Slacks) -> _Linearisation:
    """Step 1, linearise: constraint values, Jacobians and curvature at the iterate, the
    dynamics' Jacobians, and the stationarity (for ``Nonlinear`` with the costates, whose
    weighted dynamics' curvature joins the interval Hessians)."""
    scen, n, dyn, exact = lp.scen, lp.n, lp.dyn, lp.exact
    s, v, z = st.s, st.v, st.lam
    te = s[0, 3 * n]
    d = _derivatives(scen, s, v, z.node, z.interval, exact, lp.opts.ip.hessian_nodes, dyn, lp.opts.ip.dynamics_curvature)
    if lp.slacks:
        w_n, w_i = w.node, w.interval
        r_n, r_i = d.c_node + w_n, d.c_int + w_i
    else:
        w_n, w_i, r_n, r_i = -d.c_node, -d.c_int, None, None
    # optimality of the current iterate, from the derivatives just computed
    r_t = stage_terminal(scen, s[-1], dyn)
    lam_eff = z.terminal + lp.rho_t * r_t
    dfc_nl = None
    if lp.linear:
        a_k, b_k = lp.a, lp.b
        stat = stationarity(scen, s, d, z.node, z.interval, lam_eff)
    else:
        a_k, b_k, dfc_nl = stage_dynamics.jacobians(dyn, s, v)
        stat, costate = stage_costates(scen, s, d, z.node, z.interval, lam_eff, a_k, b_k, dyn)
        if exact and lp.opts.ip.dynamics_curvature:  # the dynamics' curvature, weighted by the costates
            d = d._replace(h_int=d.h_int + stage_dynamics.curvature(dyn, s, v, costate))
    return _Linearisation(te, d, w_n, w_i, r_t, lam_eff, r_n, r_i, a_k, b_k, dfc_nl, stat)


def optimality(lp: _Loop, st: SolverState, mu, lin: _Linearisation) -> _Optimality:
    """Step 2, the stopping test: violation, KKT residual and duality gap of the iterate."""
    opts, z, d = lp.opts, st.lam, lin.d
    w_n, w_i = lin.w_n, lin.w_i
    comp_mu = jnp.maximum(jnp.max(jnp.abs(z.node * w_n - mu)), jnp.max(jnp.abs(z.interval * w_i - mu)))
    if lp.slacks:
        # the barrier problem's error includes the rows' residuals; the stopping test reads
        # the rows' own slacks
        comp_mu = jnp.maximum(comp_mu, jnp.maximum(jnp.max(lin.r_n), jnp.max(lin.r_i)))
        w_n, w_i = jnp.maximum(-d.c_node, 0.0), jnp.maximum(-d.c_int, 0.0)
    comp0 = jnp.maximum(jnp.max(z.node * w_n), jnp.max(z.interval * w_i))
    # the objective's distance to the optimum is bounded by the duality gap sum z w, not
    # by its largest term: with ~10^4 constraints, max z w = 1e-7 can leave 1e-3 in t_e
    gap = jnp.sum(z.node * w_n) + jnp.sum(z.interval * w_i)
    viol = violation(Constraints(d.c_node, d.c_int, lin.r_t))
    if not lp.linear:
        viol = jnp.maximum(viol, jnp.max(jnp.abs(lin.dfc)))
    kkt = jnp.maximum(lin.stat, comp0)
    converged = (viol <= opts.tol_feas) & (kkt <= opts.tol_kkt) & (gap <= opts.tol_kkt * jnp.maximum(1.0, lin.te))
    return _Optimality(viol, kkt, comp_mu, converged)


def barrier_update(lp: _Loop, mu, lin: _Linearisation, opt: _Optimality, lam_terminal):
    """Step 3, the barrier update: Ipopt's monotone rule and the terminal multiplier's AL update,
    once the barrier problem is solved to kappa_eps mu; returns (mu, lam_T) of the step."""
    opts = lp.opts
    # (the floor: stationarity stops near 1e-8 from round-off, and mu must still fall to close
    # the duality gap)
    sub_done = jnp.maximum(lin.stat, opt.comp_mu) <= jnp.maximum(opts.ip.kappa_eps * mu, 0.1 * opts.tol_kkt)
    mu = jnp.where(sub_done, jnp.maximum(lp.mu_min, jnp.minimum(opts.ip.kappa_mu * mu, mu**opts.ip.theta_mu)), mu)
    lam_t = jnp.where(sub_done, lin.lam_eff, lam_terminal)
    return mu, lam_t


def quadratic_model(lp: _Loop, st: SolverState, lin: _Linearisation, mu, lam_t, filt: Filter) -> _StepData:
    """Step 4, the quadratic model of the barrier merit at the iterate (primal-dual Hessian,
    barrier gradient), the defects the step closes and the merit at the iterate."""
    scen, n = lp.scen, lp.n
    s, v, z, d = st.s, st.v, st.lam, lin.d
    slk = (lin.w_n, lin.w_i, lin.r_n, lin.r_i) if lp.slacks else None
    model = _model(scen, s, d, z.node, z.interval, lam_t, lp.rho_t, mu, lp.dyn, slk)
    dfc = defects(scen, s, v) if lp.linear else lin.dfc
    ds0_fixed = (lp.y0 - s[0, : 3 * n] if not lp.x0_extra.shape[0] else
                 jnp.concatenate([lp.y0 - s[0, : 3 * n], lp.x0_extra - s[0, 3 * n + 1 :]]))
    scale_v = jnp.square(lin.te**3 * control_scale(scen))
    c_here = Constraints(d.c_node, d.c_int, lin.r_t)
    if lp.slacks:
        m0, theta0 = _slack_measures(scen, s, v, c_here, lin.w_n, lin.w_i, lam_t, lp.rho_t, mu)
    else:
        m0, theta0 = _merit_of(scen, s, v, c_here, lam_t, lp.rho_t, mu), jnp.zeros((), s.dtype)
    viol0 = jnp.maximum(jnp.max(d.c_node), jnp.max(d.c_int))
    return _StepData(s, v, z, lin, mu, lam_t, model, dfc, ds0_fixed, scale_v, c_here, m0, theta0, viol0, filt)


def newton_direction(lp: _Loop, p: _StepData, reg):
    """Step 5a, the Newton direction: the Riccati factorization of the model with the
    Levenberg-Marquardt damping reg (scaled per variable) and its back-substitution;
    returns (factorization, step)."""
    lin, model, n = p.lin, p.model, lp.n
    fac = lp.factorize(model, lin.a_k, lin.b_k, 3 * n, reg / p.scale_v, jnp.reshape(reg / lin.te**2, (1,)), lp.free_index)
    stp = lp.back_substitute(fac, model.g_s, model.g_v, lin.a_k, lin.b_k, p.dfc, p.ds0_fixed, 3 * n, lp.free_index)
    return fac, stp


def corrector(lp: _Loop, p: _StepData, fac, stp):
    """Step 5b, Mehrotra's corrector (``ip.corrector``): a second back-substitution with the
    complementarity term dw dz, kept where it is a descent direction; returns (step, r_n, r_i)."""
    lin, model, mu, z, n = p.lin, p.model, p.mu, p.z, lp.n
    w_n, w_i = lin.w_n, lin.w_i
    r_n, r_i = jnp.zeros_like(w_n), jnp.zeros_like(w_i)
    if not lp.opts.ip.corrector:
        return stp, r_n, r_i
    # Mehrotra's second-order correction of the complementarity at the same mu:
    # w z = mu linearised drops dw dz; where a dual must grow several-fold the
    # predictor's slack overshoots by the same factor (a ~ 1 / (1 + dz / z))
    pc_n, pc_i = _linear_change(lin.d, stp.ds, stp.dv)
    if lp.slacks:  # the slacks' step is -(r + J d)
        pc_n, pc_i = pc_n + lin.r_n, pc_i + lin.r_i
    r_n = -pc_n * _dual_direction(mu, w_n, z.node, pc_n)  # dw dz
    r_i = -pc_i * _dual_direction(mu, w_i, z.interval, pc_i)
    r_n = jnp.where(jnp.all(jnp.isfinite(r_n)), r_n, 0.0)
    r_i = jnp.where(jnp.all(jnp.isfinite(r_i)), r_i, 0.0)
    # the barrier gradient J^T (mu / w) becomes J^T ((mu - r) / w)
    g_s_c, g_v_c = _pull_back(lin.d, -r_n / w_n, -r_i / w_i)
    stp_c = lp.back_substitute(fac, model.g_s + g_s_c, model.g_v + g_v_c, lin.a_k, lin.b_k, p.dfc, p.ds0_fixed, 3 * n,
                               lp.free_index)
    slope_c = jnp.sum(model.g_s * stp_c.ds) + jnp.sum(model.g_v * stp_c.dv)
    use = jnp.all(jnp.isfinite(stp_c.ds)) & jnp.all(jnp.isfinite(stp_c.dv)) & (slope_c < 0.0)
    stp = jax.tree_util.tree_map(lambda c_, p_: jnp.where(use, c_, p_), stp_c, stp)
    r_n, r_i = jnp.where(use, r_n, 0.0), jnp.where(use, r_i, 0.0)
    return stp, r_n, r_i


def _slack_step(p: _StepData, ds, dv, slope):
    """The slack form's step of the slacks dw = -(r + J d), the longest step length that keeps
    them above 1 % of their values, and the barrier objective's slope along (d, dw) from the
    model's slope g^T d; returns (dw_n, dw_i, alpha_max, slope)."""
    lin, w_n, w_i = p.lin, p.lin.w_n, p.lin.w_i
    dc_n, dc_i = _linear_change(lin.d, ds, dv)
    dw_n, dw_i = -(lin.r_n + dc_n), -(lin.r_i + dc_i)
    a_max = jnp.minimum(_max_step(w_n, dw_n), _max_step(w_i, dw_i))
    sig_r_n, sig_r_i = p.z.node / w_n * lin.r_n, p.z.interval / w_i * lin.r_i
    slope = (slope - jnp.sum(sig_r_n * dc_n) - jnp.sum(sig_r_i * dc_i)
             + p.mu * (jnp.sum(lin.r_n / w_n) + jnp.sum(lin.r_i / w_i)))
    return dw_n, dw_i, a_max, slope


def _filter_test(lp: _Loop, p: _StepData, c_try: Constraints, phi, theta, al, slope):
    """The slack form's acceptance of a trial (phi, theta) at step length al (``line_search``):
    (accepted, whether it is an Armijo step, which leaves no filter entry)."""
    switch = (slope < 0.0) & (al * (-slope) ** SWITCH_S_PHI > SWITCH_DELTA * p.theta0**SWITCH_S_THETA)
    armijo_step = switch & (p.theta0 <= p.filt.theta_min)
    armijo = phi <= p.m0 + lp.opts.armijo * al * slope
    decrease = (theta <= (1.0 - FILTER_GAMMA_THETA) * p.theta0) | (phi <= p.m0 - FILTER_GAMMA_PHI * p.theta0)
    ok = _filter_accepts(p.filt, theta, phi) & jnp.isfinite(phi) & jnp.where(armijo_step, armijo, decrease)
    # no row may be violated by more than VIOLATION_CAP (or the iterate's own violation)
    worst = jnp.maximum(jnp.max(c_try.node), jnp.max(c_try.interval))
    return ok & (worst <= jnp.maximum(VIOLATION_CAP, p.viol0)), armijo_step


def line_search(lp: _Loop, p: _StepData, stp):
    """Step 5c, the line search: the first trial at the fraction to the boundary of the
    linearised slacks (``ip.tau_linear``), then halving until Armijo's condition on the barrier
    merit holds at a trial that keeps every exact slack above 1 % of its value. With
    ``ip.slacks`` the slacks take their own step -(r + J d) (fraction to the boundary on it, no
    test of the exact rows) and a trial must be acceptable to the filter: it lowers the rows'
    residual theta or the barrier objective phi against the iterate and every filter entry, or,
    where theta is small and the step promises enough decrease of phi (the switching condition),
    satisfies Armijo's condition on phi (Waechter and Biegler 2006). Returns (accepted, alpha,
    first trial, ds, dv, constraints at the accepted trial, slacks there, filter)."""
    scen, opts, n = lp.scen, lp.opts, lp.n
    s, v, lin, model = p.s, p.v, p.lin, p.model
    w_n, w_i = lin.w_n, lin.w_i
    slope = jnp.sum(model.g_s * stp.ds) + jnp.sum(model.g_v * stp.dv)
    finite = jnp.all(jnp.isfinite(stp.ds)) & jnp.all(jnp.isfinite(stp.dv)) & jnp.isfinite(slope)
    ds = jnp.where(finite, stp.ds, 0.0)
    dv = jnp.where(finite, stp.dv, 0.0)
    a_max = jnp.minimum(1.0, 0.3 * lin.te / jnp.maximum(jnp.abs(ds[0, 3 * n]), 1e-300))
    if lp.slacks:
        # the model's slope g^T d = -d^T H d: a step along which the damped model is not convex
        # is refused (more damping), as an inertia correction would
        descent = finite & (slope < 0.0)
        dw_n, dw_i, a_w, slope = _slack_step(p, ds, dv, slope)
        a_max = jnp.minimum(a_max, a_w)
    else:
        if opts.ip.tau_linear > 0.0:
            # the first trial stops where a linearised slack would fall below
            # 1 - ip.tau_linear of its value: after a cut of mu the active slacks must
            # shrink by up to 1000x, and halving from alpha = 1 (rejected by the fraction to
            # the boundary) shrank them 2x per iteration
            dc_n, dc_i = _linear_change(lin.d, ds, dv)
            a_lin = jnp.minimum(_max_step(w_n, -dc_n, opts.ip.tau_linear), _max_step(w_i, -dc_i, opts.ip.tau_linear))
            a_max = jnp.minimum(a_max, a_lin)
        descent = finite & (slope < 0.0)

    def accept(al):
        """(accepted, constraints, slacks, whether the step is Armijo's) at step length al."""
        s_try, v_try = _trial(lp, s, v, ds, dv, al)
        if not lp.slacks:
            val, c_try = barrier_merit(scen, s_try, v_try, p.lam_t, lp.rho_t, p.mu, w_n, w_i, lp.dyn)
            ok = (val <= p.m0 + opts.armijo * al * slope) & jnp.isfinite(val)
            return ok, c_try, w_n, w_i, ok
        c_try = stage_constraints(scen, s_try, v_try, lp.dyn)
        wn_try = _reset_slacks(w_n + al * dw_n, c_try.node)
        wi_try = _reset_slacks(w_i + al * dw_i, c_try.interval)
        phi, theta = _slack_measures(scen, s_try, v_try, c_try, wn_try, wi_try, p.lam_t, lp.rho_t, p.mu)
        ok, armijo_step = _filter_test(lp, p, c_try, phi, theta, al, slope)
        return ok, c_try, wn_try, wi_try, armijo_step

    # sequential backtracking (most iterations take the first or second trial; a
    # parallel search over all n_alpha lengths cost a third of the solve time)
    def ls_cond(x):
        j, ok = x[0], x[1]
        return ~ok & (j < opts.n_alpha) & descent

    def ls_body(x):
        j = x[0]
        ok, c_try, wn_try, wi_try, f_type = accept(a_max * 0.5**j)
        return jnp.where(ok, j, j + 1), ok, c_try, wn_try, wi_try, f_type

    # the accepted trial's constraints serve the dual update (no further evaluation)
    j, ok, c_try, wn_try, wi_try, f_type = jax.lax.while_loop(
        ls_cond, ls_body, (jnp.zeros((), jnp.int32), jnp.zeros((), bool), p.c_here, w_n, w_i, jnp.zeros((), bool)))
    alpha = jnp.where(ok, a_max * 0.5**j, 0.0)
    pick = jax.tree_util.tree_map(lambda a_, b_: jnp.where(ok, a_, b_), (c_try, wn_try, wi_try), (p.c_here, w_n, w_i))
    filt = p.filt
    if lp.slacks:  # a step that was not Armijo's leaves the iterate's pair in the filter
        grown = _filter_add(filt, p.theta0, p.m0)
        filt = jax.tree_util.tree_map(lambda a_, b_: jnp.where(ok & ~f_type, a_, b_), grown, filt)
    return ok, alpha, a_max, ds, dv, pick[0], pick[1], pick[2], filt


def damped_step(lp: _Loop, p: _StepData, reg0) -> _Step:
    """Step 5, the damped Newton step: direction, corrector and line search, with the
    Levenberg-Marquardt damping raised (x10) until the line search accepts, at most
    ``ip.reg_tries`` times."""
    opts = lp.opts

    def attempt(reg):
        fac, stp = newton_direction(lp, p, reg)
        stp, r_n, r_i = corrector(lp, p, fac, stp)
        ok, al, a_max, ds, dv, c_acc, wn, wi, filt = line_search(lp, p, stp)
        return ok, al, a_max, ds, dv, c_acc, r_n, r_i, wn, wi, filt

    def retry_cond(x):
        k, acc = x[0], x[2]
        return ~acc & (k < opts.ip.reg_tries)

    def retry_body(x):
        k, reg = x[0], x[1]
        reg = jnp.where(k == 0, reg, jnp.maximum(reg * 10.0, 1e-8))
        return (k + 1, reg, *attempt(reg))

    s, v, w_n, w_i = p.s, p.v, p.lin.w_n, p.lin.w_i
    zeros_s, zeros_v = jnp.zeros_like(s), jnp.zeros_like(v)
    return _Step(*jax.lax.while_loop(
        retry_cond, retry_body, (jnp.zeros((), jnp.int32), reg0, jnp.zeros((), bool), jnp.zeros((), s.dtype),
                                 jnp.ones((), s.dtype), zeros_s, zeros_v, p.c_here, jnp.zeros_like(w_n), jnp.zeros_like(w_i),
                                 w_n, w_i, p.filt)
    ))


def _report_step(p: _StepData, step: _Step, dc_n, dc_i) -> None:
    """``verbose >= 2``: the step length, the damping and the rows that limit the step (a host
    callback)."""
    w_n, w_i, z = p.lin.w_n, p.lin.w_i, p.z
    rn = jnp.where(dc_n > 0.0, w_n / jnp.where(dc_n > 0.0, dc_n, 1.0), jnp.inf)
    ri = jnp.where(dc_i > 0.0, w_i / jnp.where(dc_i > 0.0, dc_i, 1.0), jnp.inf)
    jn, ji = jnp.argmin(rn), jnp.argmin(ri)
    jax.debug.callback(_print_step, step.alpha, step.alpha_first, step.tries, step.reg, jn, rn.reshape(-1)[jn], ji,
                       ri.reshape(-1)[ji], w_n.reshape(-1)[jn], z.node.reshape(-1)[jn], w_n.shape[1])


def update_primal(lp: _Loop, p: _StepData, step: _Step):
    """Step 6a, the primal update: (s, v) + alpha (ds, dv), the states rolled out from the fixed
    start (linear dynamics) or through f (``Nonlinear``)."""
    s, v, al, ds, dv = p.s, p.v, step.alpha, step.ds, step.dv
    if lp.linear:
        s_new = rollout(lp.y0, (s + al * ds)[0, 3 * lp.n], v + al * dv, lp.scen.N)
        v_new = v + al * dv
    else:
        s_new, v_new = _trial(lp, s, v, ds, dv, al)
    return s_new, v_new


def update_duals(p: _StepData, step: _Step, dc_n, dc_i):
    """Step 6b, the dual update: z + alpha_z dz from the linearised complementarity (with the
    corrector's term), alpha_z the fraction to the boundary, then Ipopt's safeguard
    z in [mu / (kappa w), kappa mu / w] at the new slacks."""
    mu, z, w_n, w_i, c_new = p.mu, p.z, p.lin.w_n, p.lin.w_i, step.c_new
    if p.lin.r_n is not None:  # slack form: the slacks' step is -(r + J d)
        dc_n, dc_i = dc_n + p.lin.r_n, dc_i + p.lin.r_i
    # dual step: z + dz = (mu - r) / w + sigma J dx (linearised complementarity)
    dz_n = _dual_direction(mu, w_n, z.node, dc_n, step.r_n)
    dz_i = _dual_direction(mu, w_i, z.interval, dc_i, step.r_i)
    az = jnp.minimum(_max_step(z.node, dz_n), _max_step(z.interval, dz_i))
    az = jnp.where(step.accepted, az, 0.0)
    if p.lin.r_n is not None:
        wn_new, wi_new = step.w_n, step.w_i
    else:
        wn_new, wi_new = jnp.maximum(-c_new.node, 1e-300), jnp.maximum(-c_new.interval, 1e-300)
    zn = jnp.clip(z.node + az * dz_n, mu / (KAPPA_SIGMA * wn_new), KAPPA_SIGMA * mu / wn_new)
    zi = jnp.clip(z.interval + az * dz_i, mu / (KAPPA_SIGMA * wi_new), KAPPA_SIGMA * mu / wi_new)
    return zn, zi


def update_damping(lp: _Loop, step: _Step):
    """Step 6c, the damping for the next iteration: an inertia correction, raised only when no
    step was found (``damped_step``), lowered after every step accepted at the first damping
    (short steps come from the boundary, not the model)."""
    acc, k, reg = step.accepted, step.tries, step.reg
    reg_new = jnp.where(acc & (k <= 1), reg / DAMPING_DECREASE, jnp.where(acc, reg, reg * 10.0))
    return jnp.clip(reg_new, lp.opts.ip.reg_min, 1e12)


def newton_iteration(lp: _Loop, st: SolverState, lin: _Linearisation, mu, lam_t, filt: Filter) -> _NewIterate:
    """Steps 4 to 6 from an iterate that has not converged: model, damped step, updates."""
    p = quadratic_model(lp, st, lin, mu, lam_t, filt)
    step = damped_step(lp, p, st.reg)
    dc_n, dc_i = _linear_change(lin.d, step.ds, step.dv)
    if lp.opts.verbose >= 2:
        _report_step(p, step, dc_n, dc_i)
    s_new, v_new = update_primal(lp, p, step)
    zn, zi = update_duals(p, step, dc_n, dc_i)
    reg_new = update_damping(lp, step)
    finite = jnp.all(jnp.isfinite(s_new)) & jnp.all(jnp.isfinite(v_new)) & jnp.all(jnp.isfinite(zn)) & jnp.all(jnp.isfinite(zi))
    stuck = ~step.accepted & (step.reg >= 1e11)
    w_new = Slacks(step.w_n, step.w_i) if lp.slacks else Slacks(-step.c_new.node, -step.c_new.interval)
    return _NewIterate(s_new, v_new, zn, zi, reg_new, finite, stuck, w_new, step.filt)


def _no_step(st: SolverState, w: Slacks, filt: Filter) -> _NewIterate:
    """The converged iterate, unchanged."""
    z = st.lam
    return _NewIterate(st.s, st.v, z.node, z.interval, st.reg, jnp.ones((), bool), jnp.zeros((), bool), w, filt)


def next_state(lp: _Loop, carry: IPCarry, lin: _Linearisation, opt: _Optimality, mu, lam_t, new: _NewIterate) -> IPCarry:
    """Step 7, the status: CONVERGED (the evaluated iterate kept), NAN (the last finite iterate
    kept), or the new iterate; and the best feasible evaluated iterate so far."""
    st, z = carry.st, carry.st.lam
    viol, kkt, converged = opt.viol, opt.kkt, opt.converged
    # ``violation`` and ``kkt`` describe the last iterate whose derivatives were evaluated
    # (with the terminal multiplier lam_T + rho_T r that the stationarity above used)
    here = st._replace(violation=viol, kkt=kkt, lam=z._replace(terminal=lin.lam_eff))
    stepped = SolverState(
        s=new.s, v=new.v, lam=Multipliers(new.z_node, new.z_int, lam_t), rho=lp.rho_t, reg=new.reg,
        outer=st.outer + 1, inner_total=st.inner_total + 1, violation=viol, kkt=kkt,
        status=jnp.asarray(int(Status.MAX_ITERATIONS), jnp.int32), done=new.stuck, stall=st.stall, still=st.still,
    )
    nan = here._replace(status=jnp.asarray(int(Status.NAN), jnp.int32), done=jnp.ones((), bool))
    conv = here._replace(status=jnp.asarray(int(Status.CONVERGED), jnp.int32), done=jnp.ones((), bool))
    state = jax.tree_util.tree_map(lambda c_, n_, s_: jnp.where(converged, c_, jnp.where(new.finite, s_, n_)), conv, nan, stepped)
    # keep the best feasible evaluated iterate (lowest KKT residual)
    better = (viol <= lp.opts.tol_feas) & (kkt <= carry.best.kkt)
    best = jax.tree_util.tree_map(lambda a_, b_: jnp.where(better, a_, b_), here, carry.best)
    stepped_on = ~converged & new.finite
    w = jax.tree_util.tree_map(lambda a_, b_: jnp.where(stepped_on, a_, b_), new.w, carry.w)
    filt = jax.tree_util.tree_map(lambda a_, b_: jnp.where(stepped_on, a_, b_), new.filt, carry.filt)
    return IPCarry(state, mu, best, w, filt)


def ip_iteration(lp: _Loop, carry: IPCarry) -> IPCarry:
    """One interior-point iteration, the steps in order (module doc)."""
    st = carry.st
    lin = linearise(lp, st, carry.w)
    opt = optimality(lp, st, carry.mu, lin)
    mu, lam_t = barrier_update(lp, carry.mu, lin, opt, st.lam.terminal)
    # the converged iterate's derivatives served the stopping test: no step from it
    # a new barrier problem starts with an empty filter
    filt = carry.filt
    filt = jax.tree_util.tree_map(lambda e_, f_: jnp.where(mu < carry.mu, e_, f_),
                                  _empty_filter(filt.theta_max, filt.theta_min, filt.phi.dtype), filt)
    new = jax.lax.cond(opt.converged, lambda _: _no_step(st, carry.w, filt),
                       lambda _: newton_iteration(lp, st, lin, mu, lam_t, filt), None)
    return next_state(lp, carry, lin, opt, mu, lam_t, new)


def ip_iterations(scen: Scenario, carry: IPCarry, stop_at, opts: SolverOptions, dyn=None) -> IPCarry:
    """Interior-point iterations (``ip_iteration``) from ``carry`` until the state is done,
    ``opts.ip.max_iterations`` iterations are reached, or the iteration count reaches ``stop_at``
    ([] int, traced: one compiled program serves every chunk length). ``dyn``: the stage
    dynamics (``interior_point``).

    With ``dynamics.Nonlinear`` each iteration linearises f per interval (A_k, B_k), takes the
    costates from the adjoint sweep of the stationarity test, adds their curvature
    sum_k lambda_{k+1}^T d2f to the interval Hessians (``hessian = 'exact'``; Gauss-Newton
    drops it), and the line search's trial points are roll-outs of the trial controls and final
    time through f: the iterates stay on the dynamics (defects at round-off, which the
    feasibility test includes), and the merit needs no defect term."""
    lp = _loop(scen, carry.st.s.dtype, opts, dyn)

    def cond(carry: IPCarry):
        return (carry.st.outer < jnp.minimum(opts.ip.max_iterations, stop_at)) & ~carry.st.done

    return jax.lax.while_loop(cond, lambda c: ip_iteration(lp, c), carry)


def ip_result(carry: IPCarry, xp=jnp) -> SolverState:
    """The solver state at the end of the loop: at the iteration cap, the best feasible evaluated
    iterate where there is one (``xp``: ``jax.numpy`` in a program, ``numpy`` on the host)."""
    st, best = carry.st, carry.best
    use_best = ~st.done & xp.isfinite(best.kkt)
    keep = dict(outer=st.outer, inner_total=st.inner_total, status=st.status, done=st.done)
    return jax.tree_util.tree_map(lambda a_, b_: xp.where(use_best, a_, b_), best._replace(**keep), st)


__all__ = ["IPCarry", "barrier_merit", "stage_constraints", "structured_node_curvature", "stage_costates", "stage_terminal", "interior_point", "ip_iterations", "ip_result", "ip_start", "interior_start", "interior_start_constraints", "strictly_inside"]
