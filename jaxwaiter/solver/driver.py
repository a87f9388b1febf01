"""The solver loop of the chosen method: ``opts.method`` = 'ip' (interior point, ``ip.py``) or
'al' (augmented Lagrangian, ``al.py``). Both return the shared ``al.SolverState``, so the
post-processing, the polish, the warm start and the sensitivities do not depend on the method."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from ..scenario.scenario import Scenario
from .al import Multipliers, SolverState
from .al import run as al_run
from .options import SolverOptions
from .status import Status

METHODS = ("ip", "al")


def run(scen: Scenario, s0, v0, lam0: Multipliers, rho0, opts: SolverOptions) -> SolverState:
    """Solve from the iterate (s0, v0) with multipliers ``lam0`` and penalty ``rho0`` (the
    latter used by 'al' only). For 'ip' a start on the constraints' boundary (a previous
    optimum) is first moved inside by slowing it down (``ip.interior_start``); an 'ip' solve
    that ends unconverged gets the active-set polish (``polish.py``)."""
    if opts.method == "al":
        return al_run(scen, s0, v0, lam0, rho0, opts)
    if opts.method != "ip":
        raise ValueError(f"SolverOptions.method = {opts.method!r} is invalid: one of {METHODS}")
    from .ip import interior_point, interior_start

    s0, v0 = interior_start(scen, s0, v0)
    st = interior_point(scen, s0, v0, lam0, rho0, opts)
    if opts.polish_steps <= 0:
        return st
    from .polish import polish

    broken = (st.status == int(Status.NAN)) | (st.status == int(Status.INFEASIBLE)) | (st.status == int(Status.CONVERGED))
    return jax.lax.cond(broken, lambda x: x, lambda x: polish(scen, x, opts), st)


__all__ = ["METHODS", "run"]
