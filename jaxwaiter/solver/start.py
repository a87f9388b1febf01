"""The solver's default start: the initial-guess program (``init.initial_guess``) with zero
multipliers, and, where no start is found, the status and reason (``reason.start_failure``)."""

from __future__ import annotations

import jax.numpy as jnp

from ..problem import constraint_names
from ..scenario.scenario import Scenario
from .init import initial_guess
from .kkt import zero_multipliers
from .options import SolverOptions
from .programs import cached
from .reason import start_failure
from .status import Status


def _initial(scen: Scenario, margin, fraction):
    g = initial_guess(scen, margin=margin, margin_fraction=fraction)
    return g, zero_multipliers(scen, g.s, g.v)


def default_start(scen: Scenario, opts: SolverOptions):
    """(s0, v0, lam0, rho0, feasible, status, reason, compile seconds) of the default initial guess;
    ``status``: where no start was found, INFEASIBLE with a certificate (a row violated at the
    start or goal, fixed at rest), else MAX_ITERATIONS (no start along the default path: not a
    proof that none exists)."""
    exe, ct = cached("init", _initial, (opts.init_margin, opts.init_margin_fraction), scen, show=opts.verbose >= 1)
    guess, lam0 = exe(scen)
    feasible, reason = bool(guess.feasible), ""
    status = int(Status.MAX_ITERATIONS)
    if not feasible:
        status, reason = start_failure(constraint_names(scen), guess.check, opts)
    return guess.s, guess.v, lam0, jnp.asarray(opts.al.rho_init), feasible, status, reason, ct


__all__ = ["default_start"]
