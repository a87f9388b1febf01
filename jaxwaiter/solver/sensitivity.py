"""Derivatives of the optimum with respect to the scenario's numbers (implicit function theorem).

The solver's iterations are not differentiated. Instead ``optimum`` is a ``jax.custom_jvp``
whose tangent rule differentiates the optimality conditions at the solution. With the
dynamics eliminated the decision vector is z = (v [N, m] flattened, t_e) [nz], the node states
are the (linear) roll-out s(z, theta), and at a strict local optimum with active set A

    grad_z L(z, lam, theta) = 0,     c_A(z, theta) = 0          (L = J + lam^T c)

so a change theta_dot of the parameters moves the optimum by (z_dot, lam_dot_A) solving

    [ H     J_A^T ] [ z_dot     ]     [ d/dtheta grad_z L . theta_dot ]
    [ J_A   0     ] [ lam_dot_A ] = - [ d/dtheta c_A      . theta_dot ]

H is the Hessian of the Lagrangian in z, assembled from the per-node and per-interval blocks
(the same stage structure the Newton steps use) through the constant roll-out map, and J_A
the Jacobian of the active constraints. A constraint counts as active where its multiplier
exceeds ``ACTIVE_REL`` times the largest one (the terminal equalities always); at most nz of
them are kept (the largest multipliers), which is all a vertex-like optimum can have under
LICQ, so the system has the static size 2 nz. The rule is linear in theta_dot and built from
transposable operations, so forward mode (``jax.jvp``, ``jax.jacfwd``) and reverse mode
(``jax.grad``, ``jax.jacrev``, via JAX's linearise-and-transpose) both work, also under
``vmap``.

Valid where the active set does not change under the perturbation and strict
complementarity holds; the derivative is one-sided at a change of the active set. The
accuracy follows the solver's: derivatives are those of the iterate's optimality system.
The envelope theorem is the special case d J* / d theta = d L / d theta at fixed (z, lam).
"""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from ..problem import interval_constraints, n_dof, node_constraints, smoothing_residual, start_state, terminal_residual
from ..scenario.scenario import Scenario
from .al import Multipliers, SolverState, constraints, lagrangian
from .driver import run
from .init import rollout
from .options import SolverOptions

ACTIVE_REL = 1e-6
"""A multiplier above this fraction of the largest multiplier marks an active constraint."""

NEWTON_EULER = "arrays"
"""The form of the Newton-Euler pass in the tangent rule (``problem.NEWTON_EULER_FORMS``; same
numbers as the solver's 'components'). Reverse mode transposes the rule, which differentiates
the node constraints three times: from the component form the compile of that program was
killed at 16 GB (paper, N = 30), from the array form it peaks at 3.9 GB and takes 100 s (the
whole ``optimal_time_gradient`` call, initial guess and solve included: 4.8 GB, 134 s)."""


def _z_of(scen: Scenario, s, v):
    n = n_dof(scen)
    return jnp.concatenate([v.ravel(), s[0, 3 * n : 3 * n + 1]])


def _traj(scen: Scenario, z):
    """(s [N+1, ns], v [N, m]) of the decision vector z (the exact roll-out from the start)."""
    n, N = n_dof(scen), scen.N
    v = z[:-1].reshape(N, n)
    return rollout(start_state(scen), z[-1], v, N), v


def _all_constraints(scen: Scenario, z):
    s, v = _traj(scen, z)
    c = constraints(scen, s, v, NEWTON_EULER)
    return jnp.concatenate([c.node.ravel(), c.interval.ravel(), c.terminal])


def _flat_lam(lam: Multipliers):
    return jnp.concatenate([lam.node.ravel(), lam.interval.ravel(), lam.terminal])


def _reduced_lagrangian(scen: Scenario, z, lam: Multipliers):
    s, v = _traj(scen, z)
    return lagrangian(scen, s, v, lam, NEWTON_EULER)


def reduced_hessian(scen: Scenario, z, lam: Multipliers):
    """[nz, nz] Hessian of the Lagrangian in z, from the stage blocks and the roll-out map."""
    n, N = n_dof(scen), scen.N
    ns = 3 * n + 1
    s, v = _traj(scen, z)
    # the roll-out is linear in z: its Jacobian is exact and constant
    m_s = jax.jacfwd(lambda zz: _traj(scen, zz)[0])(z)  # [N+1, ns, nz]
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
    s, v = _traj(scen, z)
    m_s = jax.jacfwd(lambda zz: _traj(scen, zz)[0])(z)
    m_v = jnp.eye(N * n + 1, dtype=z.dtype)[:-1].reshape(N, n, N * n + 1)
    j_node = jax.vmap(jax.jacfwd(lambda x: node_constraints(scen, x, NEWTON_EULER)))(s)  # [N+1, mn, ns]
    j_int = jax.vmap(jax.jacfwd(lambda xu: interval_constraints(scen, xu[:ns], xu[ns:])))(jnp.concatenate([s[:-1], v], axis=1))
    j_term = jax.jacfwd(lambda x: terminal_residual(scen, x))(s[-1])
    m_xu = jnp.concatenate([m_s[:-1], m_v], axis=1)
    rows_node = jnp.einsum("ica,ian->icn", j_node, m_s).reshape(-1, z.shape[0])
    rows_int = jnp.einsum("ica,ian->icn", j_int, m_xu).reshape(-1, z.shape[0])
    return jnp.concatenate([rows_node, rows_int, j_term @ m_s[-1]], axis=0)


def active_selection(scen: Scenario, lam: Multipliers, nz: int):
    """(indices [K], mask [K]) of the constraints treated as active: the K = min(nz, rows)
    largest multipliers, terminal equalities first, masked by the ACTIVE_REL threshold."""
    lam_in = jnp.concatenate([lam.node.ravel(), lam.interval.ravel()])
    n_term = lam.terminal.shape[0]
    score = jnp.concatenate([lam_in, jnp.full((n_term,), jnp.inf, lam_in.dtype)])
    k = min(nz, score.shape[0])
    top, idx = jax.lax.top_k(score, k)
    thresh = ACTIVE_REL * jnp.maximum(jnp.max(lam_in), 1e-300)
    mask = (top > thresh) & (top > 0.0)
    return idx, mask


def kkt_tangent(scen: Scenario, st: SolverState, dscen: Scenario):
    """Tangents (s_dot, v_dot, lam_dot) of the optimum in the direction dscen of the scenario's
    numbers (module doc)."""
    n = n_dof(scen)
    z = _z_of(scen, st.s, st.v)
    nz = z.shape[0]
    lam = st.lam
    idx, mask = active_selection(scen, lam, nz)
    maskf = mask.astype(z.dtype)
    hess = reduced_hessian(scen, z, lam)
    jac = constraint_jacobian(scen, z)[idx] * maskf[:, None]
    k = idx.shape[0]
    kkt = jnp.block([[hess, jac.T], [jac, jnp.diag(1.0 - maskf)]])

    def grad_l(sc):
        return jax.grad(lambda zz: _reduced_lagrangian(sc, zz, lam))(z)

    _, a = jax.jvp(grad_l, (scen,), (dscen,))
    _, b = jax.jvp(lambda sc: _all_constraints(sc, z), (scen,), (dscen,))
    rhs = -jnp.concatenate([a, b[idx] * maskf])
    sol = jnp.linalg.solve(kkt, rhs)
    dz, dlam_sel = sol[:nz], sol[nz:] * maskf
    m_total = _flat_lam(lam).shape[0]
    dlam_flat = jnp.zeros((m_total,), z.dtype).at[idx].set(dlam_sel)
    _, (ds, dv) = jax.jvp(_traj, (scen, z), (dscen, dz))
    sizes = np.cumsum([lam.node.size, lam.interval.size])
    dlam = Multipliers(
        dlam_flat[: sizes[0]].reshape(lam.node.shape),
        dlam_flat[sizes[0] : sizes[1]].reshape(lam.interval.shape),
        dlam_flat[sizes[1] :],
    )
    del k, n
    return ds, dv, dlam


def _zero_tangent(x):
    x = jnp.asarray(x)
    if jnp.issubdtype(x.dtype, jnp.inexact):
        return jnp.zeros_like(x)
    return np.zeros(x.shape, dtype=jax.dtypes.float0)


@partial(jax.custom_jvp, nondiff_argnums=(5,))
def optimum(scen: Scenario, s0, v0, lam0: Multipliers, rho0, opts: SolverOptions) -> SolverState:
    """``driver.run`` (the chosen method) from (s0, v0, lam0, rho0), differentiable in ``scen`` through the optimality
    conditions at the solution (module doc); the start has no influence on the derivative."""
    return run(scen, s0, v0, lam0, rho0, opts)  # the polish runs inside the loop


@optimum.defjvp
def _optimum_jvp(opts, primals, tangents):
    scen, s0, v0, lam0, rho0 = primals
    dscen = tangents[0]
    st = run(scen, s0, v0, lam0, rho0, opts)
    ds, dv, dlam = kkt_tangent(scen, st, dscen)
    dst = jax.tree_util.tree_map(_zero_tangent, st)
    dst = dst._replace(s=ds, v=dv, lam=dlam)
    return st, dst


__all__ = ["ACTIVE_REL", "NEWTON_EULER", "active_selection", "constraint_jacobian", "kkt_tangent", "optimum", "reduced_hessian"]
