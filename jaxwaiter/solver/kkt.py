"""The optimality (KKT) algebra shared by the solver methods, the active-set polish, the
post-processing and the sensitivities.

Two views of one problem. Multiple shooting: node states S [N+1, ns] (ns = 3n+1, t_e in column
3n) and controls V [N, n], coupled by the defects A s_k + B v_k - s_{k+1} = 0. Dynamics
eliminated: the decision vector z = (V flattened, t_e) [nz], nz = N n + 1, and the node states
the exact (linear) roll-out S(z) from the start. The Lagrangian is L = J + lam^T c with the
constraint values c (<= 0 node and interval rows, == 0 terminal rows); the stationarity measure
is the reduced gradient of L in z scaled by each variable's typical size, the complementarity
max |lam_i c_i|.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from ..problem import (
    control_scale,
    integrator_matrices,
    interval_constraints,
    n_dof,
    node_constraints,
    objective,
    smoothing_residual,
    start_state,
    terminal_residual,
)
from ..scenario.scenario import Scenario
from .integrator import rollout
from .types import Constraints, Multipliers


def constraints(scen: Scenario, s, v, newton_euler: str = "components") -> Constraints:
    """All constraint values of the iterate (S, V) (``newton_euler``: ``problem.NEWTON_EULER_FORMS``)."""
    cn = jax.vmap(lambda x: node_constraints(scen, x, newton_euler))(s)
    ci = jax.vmap(lambda x, u: interval_constraints(scen, x, u))(s[:-1], v)
    return Constraints(cn, ci, terminal_residual(scen, s[-1]))


def zero_multipliers(scen: Scenario, s, v) -> Multipliers:
    """Zero multipliers shaped like the constraints of (S, V), from their shapes alone (no
    evaluation compiled)."""
    shape = jax.eval_shape(lambda: constraints(scen, s, v))
    return Multipliers(*(jnp.zeros(a.shape, a.dtype) for a in shape))


def violation(c: Constraints):
    """Largest normalised violation: max(inequality, 0) and |equality|."""
    return jnp.maximum(
        jnp.maximum(jnp.max(jnp.maximum(c.node, 0.0)), jnp.max(jnp.maximum(c.interval, 0.0))),
        jnp.max(jnp.abs(c.terminal)),
    )


def defects(scen: Scenario, s, v):
    """[N, ns] shooting defects A s_k + B v_k - s_{k+1}."""
    n = n_dof(scen)
    a, b = integrator_matrices(n, scen.N, dtype=s.dtype)
    return s[:-1] @ a.T + v @ b.T - s[1:]


def lagrangian(scen: Scenario, s, v, lam: Multipliers, newton_euler: str = "components"):
    """Lagrangian J + lam^T c (dynamics eliminated by the caller)."""
    c = constraints(scen, s, v, newton_euler)
    return (
        objective(scen, s, v)
        + jnp.sum(lam.node * c.node)
        + jnp.sum(lam.interval * c.interval)
        + jnp.sum(lam.terminal * c.terminal)
    )


def scaled_stationarity(scen: Scenario, grad_v, grad_te, te):
    """Largest gradient component of the reduced Lagrangian times its variable's typical size
    (jerk: t_e^3 x the jerk scale; t_e: t_e), over max(1, t_e): the stationarity measure of
    both solvers."""
    v_scale = te**3 * control_scale(scen)
    return jnp.maximum(jnp.max(jnp.abs(grad_v * v_scale[None, :])), jnp.abs(grad_te * te)) / jnp.maximum(1.0, te)


def kkt_residual(scen: Scenario, s, v, lam: Multipliers, c: Constraints | None = None):
    """Scaled stationarity of the Lagrangian with the dynamics eliminated (autodiff through
    the exact roll-out), and complementarity max |lam_i c_i| (``c``: the constraints of (S, V)
    where already evaluated). Returns (stationarity, comp)."""
    n, N = n_dof(scen), scen.N
    y0 = start_state(scen)
    te = s[0, 3 * n]

    def lag(z):
        vv, t = z
        ss = rollout(y0, t, vv, N)
        return lagrangian(scen, ss, vv, lam)

    gv, gt = jax.grad(lag)((v, te))
    stat = scaled_stationarity(scen, gv, gt, te)
    c = constraints(scen, s, v) if c is None else c
    comp = jnp.maximum(jnp.max(jnp.abs(lam.node * c.node)), jnp.max(jnp.abs(lam.interval * c.interval)))
    return stat, comp


NEWTON_EULER = "arrays"
"""The form of the Newton-Euler pass in the tangent rule (``problem.NEWTON_EULER_FORMS``; same
numbers as the solver's 'components'). Reverse mode transposes the rule, which differentiates
the node constraints three times: from the component form the compile of that program was
killed at 16 GB (paper, N = 30), from the array form it peaks at 3.9 GB and takes 100 s (the
whole ``optimal_time_gradient`` call, initial guess and solve included: 4.8 GB, 134 s)."""


def decision_vector(scen: Scenario, s, v):
    """z = (v [N, n] flattened, t_e) [nz]: the decision vector with the dynamics eliminated."""
    n = n_dof(scen)
    return jnp.concatenate([v.ravel(), s[0, 3 * n : 3 * n + 1]])


def trajectory(scen: Scenario, z):
    """(s [N+1, ns], v [N, m]) of the decision vector z (the exact roll-out from the start)."""
    n, N = n_dof(scen), scen.N
    v = z[:-1].reshape(N, n)
    return rollout(start_state(scen), z[-1], v, N), v


def flat_constraints(scen: Scenario, z):
    """Every constraint value at z, flattened: node, interval, terminal."""
    s, v = trajectory(scen, z)
    c = constraints(scen, s, v, NEWTON_EULER)
    return jnp.concatenate([c.node.ravel(), c.interval.ravel(), c.terminal])


def flat_multipliers(lam: Multipliers):
    """The multipliers flattened in the order of ``flat_constraints``."""
    return jnp.concatenate([lam.node.ravel(), lam.interval.ravel(), lam.terminal])


def reduced_lagrangian(scen: Scenario, z, lam: Multipliers):
    """The Lagrangian J + lam^T c as a function of the decision vector z."""
    s, v = trajectory(scen, z)
    return lagrangian(scen, s, v, lam, NEWTON_EULER)


def reduced_hessian(scen: Scenario, z, lam: Multipliers):
    """[nz, nz] Hessian of the Lagrangian in z, from the stage blocks and the roll-out map."""
    n, N = n_dof(scen), scen.N
    ns = 3 * n + 1
    s, v = trajectory(scen, z)
    # the roll-out is linear in z: its Jacobian is exact and constant
    m_s = jax.jacfwd(lambda zz: trajectory(scen, zz)[0])(z)  # [N+1, ns, nz]
    m_v = jnp.eye(N * n + 1, dtype=z.dtype)[:-1].reshape(N, n, N * n + 1)  # [N, n, nz]

    def node_l(x, ln):
        return jnp.sum(ln * node_constraints(scen, x, NEWTON_EULER))

    def int_l(xu, li):
        x, u = xu[:ns], xu[ns:]
        r = smoothing_residual(scen, x, u)
        return jnp.sum(r * r) + jnp.sum(li * interval_constraints(scen, x, u))

    h_node = jax.vmap(jax.hessian(node_l))(s, lam.node)
    xu = jnp.concatenate([s[:-1], v], axis=1)
    h_int = jax.vmap(jax.hessian(int_l))(xu, lam.interval)
    h_term = jax.hessian(lambda x: jnp.sum(lam.terminal * terminal_residual(scen, x)))(s[-1])
    m_xu = jnp.concatenate([m_s[:-1], m_v], axis=1)  # [N, ns+n, nz]
    hess = jnp.einsum("ian,iab,ibm->nm", m_s, h_node, m_s)
    hess = hess + jnp.einsum("ian,iab,ibm->nm", m_xu, h_int, m_xu)
    hess = hess + m_s[-1].T @ h_term @ m_s[-1]
    return 0.5 * (hess + hess.T)


def constraint_jacobian(scen: Scenario, z):
    """[n_constraints, nz] Jacobian of every constraint (node, interval, terminal; flattened in
    that order) in z, from the stage Jacobians and the roll-out map."""
    n, N = n_dof(scen), scen.N
    ns = 3 * n + 1
    s, v = trajectory(scen, z)
    m_s = jax.jacfwd(lambda zz: trajectory(scen, zz)[0])(z)
    m_v = jnp.eye(N * n + 1, dtype=z.dtype)[:-1].reshape(N, n, N * n + 1)
    j_node = jax.vmap(jax.jacfwd(lambda x: node_constraints(scen, x, NEWTON_EULER)))(s)  # [N+1, mn, ns]
    j_int = jax.vmap(jax.jacfwd(lambda xu: interval_constraints(scen, xu[:ns], xu[ns:])))(jnp.concatenate([s[:-1], v], axis=1))
    j_term = jax.jacfwd(lambda x: terminal_residual(scen, x))(s[-1])
    m_xu = jnp.concatenate([m_s[:-1], m_v], axis=1)
    rows_node = jnp.einsum("ica,ian->icn", j_node, m_s).reshape(-1, z.shape[0])
    rows_int = jnp.einsum("ica,ian->icn", j_int, m_xu).reshape(-1, z.shape[0])
    return jnp.concatenate([rows_node, rows_int, j_term @ m_s[-1]], axis=0)


__all__ = [
    "NEWTON_EULER", "constraint_jacobian", "constraints", "decision_vector", "defects", "flat_constraints",
    "flat_multipliers", "kkt_residual", "lagrangian", "reduced_hessian", "reduced_lagrangian", "scaled_stationarity",
    "trajectory", "violation", "zero_multipliers",
]
