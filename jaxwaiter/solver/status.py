"""Result codes of a solve."""

from __future__ import annotations

import enum

import jax.numpy as jnp


class Status(enum.IntEnum):
    """Why a solve stopped."""

    CONVERGED = 0
    """Feasible within tol_feas and stationary within tol_kkt."""
    MAX_ITERATIONS = 1
    """Iteration limit reached before convergence; the best iterate is returned."""
    INFEASIBLE = 2
    """The constraints cannot be met: a constraint is violated at the start or goal, which are
    fixed at rest (a certificate: e.g. a cup that slips at rest there; the reason names the row),
    or, for the augmented Lagrangian, the penalty is at its cap with the violation stalled."""
    NAN = 3
    """A NaN or inf appeared; the last finite iterate is returned."""
    ACCEPTABLE = 4
    """Feasible within tol_feas and the objective stalled, but the KKT residual stayed above
    tol_kkt (below acceptable_kkt): a usable, not certified, optimum."""
    INVALID = 5
    """Not solved: the scenario's numbers fail a check of the scenario loader (a cup outside
    the tray, overlapping cups, a non-positive mass, friction or limit; the reason says which)."""


MESSAGES = {
    Status.CONVERGED: "converged: constraints hold and the KKT residual is below tolerance",
    Status.MAX_ITERATIONS: "iteration limit reached: not converged (see max_violation and kkt)",
    Status.INFEASIBLE: "infeasible: the constraints cannot all be met",
    Status.NAN: "NaN detected: the iteration produced non-finite values; last finite iterate returned",
    Status.ACCEPTABLE: "acceptable: constraints hold and t_e stalled, but the KKT residual is above tol_kkt",
    Status.INVALID: "invalid input: not solved, the scenario fails a check of the scenario loader",
}


def stopped_at_start(status, iterations):
    """[] bool: whether a solver state stopped INFEASIBLE before its first iteration: the
    interior point found no strictly feasible iterate near its start (not even slowed down).
    From a warm start the solve then falls back to the default start (``start.fallback``)."""
    return (jnp.asarray(status) == int(Status.INFEASIBLE)) & (jnp.asarray(iterations) == 0)


def final_status(status, max_violation, opts):
    """[] int32: the status a solve reports from its loop's ``status`` and the largest violation
    at the nodes of its last iterate (traced or on the host): never success with a constraint
    violated, so CONVERGED with ``max_violation`` above ``opts.tol_feas`` becomes MAX_ITERATIONS
    (``reason.final_reason`` says so)."""
    status = jnp.asarray(status)
    over = (status == int(Status.CONVERGED)) & (jnp.asarray(max_violation) > opts.tol_feas)
    return jnp.where(over, int(Status.MAX_ITERATIONS), status).astype(jnp.int32)
