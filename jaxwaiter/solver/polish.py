"""Active-set Newton polish of an augmented-Lagrangian iterate.

The augmented Lagrangian gets the active set right long before its multipliers and t_e have
converged (its last outer iterations crawl: the penalty is capped to keep the inner Newton
problems well conditioned). The polish fixes the active set A that the multipliers indicate
and applies Newton's method to the KKT conditions of the equality-constrained problem, in the
reduced variables z = (v, t_e) of ``sensitivity.py``:

    [ H     J_A^T ] [ dz        ]     [ grad_z J ]
    [ J_A   0     ] [ lam_A_new ] = - [ c_A      ]

(H the Hessian of the Lagrangian, the same stage-assembled matrix the sensitivities use).
The active set is re-decided at every step as {lam_i + kappa c_i > 0} (kappa =
``polish_kappa``; a primal-dual active-set, i.e. semismooth Newton, method on min(lam, -kappa c) = 0);
multipliers of inequalities that come out negative are set to zero. The Newton iterates
continue from each other; the one returned is the iterate of lowest KKT residual among those
within tol_feas (or the start's violation), so the polish never makes an iterate worse.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from ..problem import n_dof, objective
from .kkt import (
    constraint_jacobian,
    constraints,
    decision_vector,
    flat_constraints,
    kkt_residual,
    reduced_hessian,
    trajectory,
    violation,
)
from .options import SolverOptions
from .status import Status
from .types import Multipliers, SolverState


def _unflatten(lam: Multipliers, flat):
    sizes = np.cumsum([lam.node.size, lam.interval.size])
    return Multipliers(
        flat[: sizes[0]].reshape(lam.node.shape),
        flat[sizes[0] : sizes[1]].reshape(lam.interval.shape),
        flat[sizes[1] :],
    )


def newton_step(scen, z, lam: Multipliers, kappa):
    """One primal-dual active-set (semismooth Newton) step on the KKT conditions, with the
    active set {lam_i + kappa c_i > 0} (the complementarity function min(lam, -kappa c)):
    (z_new, lam_new)."""
    nz = z.shape[0]
    c_all = flat_constraints(scen, z)
    n_ineq = lam.node.size + lam.interval.size
    lam_flat = jnp.concatenate([lam.node.ravel(), lam.interval.ravel()])
    score = jnp.concatenate([lam_flat + kappa * c_all[:n_ineq], jnp.full((lam.terminal.size,), jnp.inf, z.dtype)])
    top, idx = jax.lax.top_k(score, min(nz, score.shape[0]))
    mask = top > 0.0
    maskf = mask.astype(z.dtype)
    hess = reduced_hessian(scen, z, lam)
    jac = constraint_jacobian(scen, z)[idx] * maskf[:, None]
    grad_j = jax.grad(lambda zz: objective(scen, *trajectory(scen, zz)))(z)
    c_sel = c_all[idx] * maskf
    kkt = jnp.block([[hess, jac.T], [jac, jnp.diag(1.0 - maskf)]])
    sol = jnp.linalg.solve(kkt, -jnp.concatenate([grad_j, c_sel]))
    dz, lam_sel = sol[:nz], sol[nz:] * maskf
    flat = jnp.zeros((n_ineq + lam.terminal.size,), z.dtype).at[idx].set(lam_sel)
    flat = flat.at[:n_ineq].set(jnp.maximum(flat[:n_ineq], 0.0))
    return z + dz, _unflatten(lam, flat)


def polish(scen, st: SolverState, opts: SolverOptions) -> SolverState:
    """Up to ``opts.al.polish_steps`` active-set Newton steps from the state ``st`` (module doc);
    the state's status is re-decided (CONVERGED where feasible and KKT <= tol_kkt)."""

    n = n_dof(scen)
    if opts.al.polish_steps <= 0:
        return st

    def measure(s, v, lam):
        viol = violation(constraints(scen, s, v))
        stat, comp = kkt_residual(scen, s, v, lam)
        return viol, jnp.maximum(stat, comp)

    viol0, kkt0 = measure(st.s, st.v, st.lam)
    z0 = decision_vector(scen, st.s, st.v)

    def body(carry):
        i, z, lam, best = carry
        z_new, lam_new = newton_step(scen, z, lam, opts.al.polish_kappa)
        s_new, v_new = trajectory(scen, z_new)
        viol, kkt = measure(s_new, v_new, lam_new)
        ok = (
            jnp.all(jnp.isfinite(z_new)) & jnp.isfinite(kkt) & jnp.isfinite(viol)
            & (kkt < best[3]) & (viol <= jnp.maximum(opts.tol_feas, viol0))
            & (s_new[0, 3 * n] > opts.t_min)
        )
        best = jax.tree_util.tree_map(lambda a, b: jnp.where(ok, a, b), (z_new, lam_new, viol, kkt), best)
        # continue from the new point even if it was not better (Newton may need two steps)
        fin = jnp.all(jnp.isfinite(z_new))
        return i + 1, jnp.where(fin, z_new, z), jax.tree_util.tree_map(lambda a, b: jnp.where(fin, a, b), lam_new, lam), best

    def cond(carry):
        i, _, _, best = carry
        # stop early once the KKT point is reached to round-off
        return (i < opts.al.polish_steps) & ~((best[3] <= 1e-3 * opts.tol_kkt) & (best[2] <= 1e-3 * opts.tol_feas))

    _, _, _, (z, lam, viol, kkt) = jax.lax.while_loop(cond, body, (jnp.zeros((), jnp.int32), z0, st.lam, (z0, st.lam, viol0, kkt0)))
    s, v = trajectory(scen, z)
    converged = (viol <= opts.tol_feas) & (kkt <= opts.tol_kkt)
    status = jnp.where(converged, int(Status.CONVERGED), st.status).astype(st.status.dtype)
    new = st._replace(s=s, v=v, lam=lam, violation=viol, kkt=kkt, status=status)
    # an infeasible or broken iterate is reported as it is
    keep = (st.status == int(Status.NAN)) | (st.status == int(Status.INFEASIBLE))
    return jax.tree_util.tree_map(lambda a, b: jnp.where(keep, a, b), st, new)


__all__ = ["newton_step", "polish"]
