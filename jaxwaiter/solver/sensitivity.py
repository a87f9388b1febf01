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

from ..problem import n_dof, repeated_rows
from ..scenario.scenario import Scenario
from .driver import run
from .kkt import (
    constraint_jacobian,
    decision_vector,
    flat_constraints,
    flat_multipliers,
    reduced_hessian,
    reduced_lagrangian,
    trajectory,
)
from .options import SolverOptions
from .types import Multipliers, SolverState

ACTIVE_REL = 1e-6
"""A multiplier above this fraction of the largest multiplier marks an active constraint."""

def active_selection(scen: Scenario, lam: Multipliers, nz: int):
    """(indices [K], mask [K]) of the constraints treated as active: the K = min(nz, rows)
    largest multipliers, terminal equalities first, masked by the ACTIVE_REL threshold; a row
    that repeats another (``problem.repeated_rows``) is never chosen."""
    node = jnp.where(repeated_rows(scen)[None, :], 0.0, lam.node)
    lam_in = jnp.concatenate([node.ravel(), lam.interval.ravel()])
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
    z = decision_vector(scen, st.s, st.v)
    nz = z.shape[0]
    lam = st.lam
    idx, mask = active_selection(scen, lam, nz)
    maskf = mask.astype(z.dtype)
    hess = reduced_hessian(scen, z, lam)
    jac = constraint_jacobian(scen, z)[idx] * maskf[:, None]
    k = idx.shape[0]
    kkt = jnp.block([[hess, jac.T], [jac, jnp.diag(1.0 - maskf)]])

    def grad_l(sc):
        return jax.grad(lambda zz: reduced_lagrangian(sc, zz, lam))(z)

    _, a = jax.jvp(grad_l, (scen,), (dscen,))
    _, b = jax.jvp(lambda sc: flat_constraints(sc, z), (scen,), (dscen,))
    rhs = -jnp.concatenate([a, b[idx] * maskf])
    sol = jnp.linalg.solve(kkt, rhs)
    dz, dlam_sel = sol[:nz], sol[nz:] * maskf
    m_total = flat_multipliers(lam).shape[0]
    dlam_flat = jnp.zeros((m_total,), z.dtype).at[idx].set(dlam_sel)
    _, (ds, dv) = jax.jvp(trajectory, (scen, z), (dscen, dz))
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


__all__ = ["ACTIVE_REL", "active_selection", "kkt_tangent", "optimum"]
