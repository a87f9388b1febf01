"""The start of a solve, one definition for every solve path: the default start, the warm start
from a previous solution, the fallback from a warm start the method cannot start from to the
default start, and the state of a solve that found no start.

Every function here is pure JAX: ``functional.solve_jax`` runs them traced (one program),
``jaxwaiter.solve`` runs the default start as the cached program ``init`` (``compiled_default_start``)
and turns its status code into a reason text (``reason.start_failure``), and the sensitivities
(``studies.sensitivities``) compile ``solve_start`` as their own start program.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ..problem import constraint_names, n_dof, start_state
from ..scenario.scenario import Scenario
from . import driver
from .feasibility import RestVerdict, StartCheck
from .init import initial_guess
from .integrator import rollout
from .kkt import zero_multipliers
from .options import SolverOptions
from .programs import cached
from .reason import start_failure
from .status import stopped_at_start
from .types import Multipliers, SolverState


class WarmStart(NamedTuple):
    """A starting point of the outer loop: node states ``s`` [N+1, 3m+1], controls ``v`` [N, m],
    multipliers and penalty ``rho`` []."""

    s: Any
    v: Any
    lam: Multipliers
    rho: Any


class Start(NamedTuple):
    """Where a solve begins: the iterate ``warm``; ``check``, whether a start was found and, where
    not, why (``feasibility.StartCheck``: its ``feasible`` and ``no_start_status``); ``fell_back``
    [] bool: a warm start was given, but the method could not start from it (``fallback``)."""

    warm: WarmStart
    check: StartCheck
    fell_back: Any


FOUND = StartCheck(True, -np.inf, -1, RestVerdict(-np.inf, 0, 0, -np.inf, 0, 0))
"""The check of a start that was given (a warm start): found, nothing violated."""


def default_start(scen: Scenario, opts: SolverOptions) -> Start:
    """The quintic initial guess (``init.initial_guess``) with zero multipliers and the penalty
    ``al.rho_init``; its check says whether a start was found and, where not, the status of the
    solve (``StartCheck.no_start_status``: INFEASIBLE only with the certificate of
    ``feasibility.py``, a row > 0 at the start or goal; else MAX_ITERATIONS)."""
    g = initial_guess(scen, margin=opts.init_margin, margin_fraction=opts.init_margin_fraction)
    lam = zero_multipliers(scen, g.s, g.v)
    warm = WarmStart(g.s, g.v, lam, jnp.asarray(opts.al.rho_init, g.s.dtype))
    return Start(warm, g.check, jnp.zeros((), bool))


def warm_start(scen: Scenario, sol) -> Start:
    """The warm start from a previous solution ``sol`` of a problem with the same structure (any
    object with its fields ``s``, ``v``, ``multipliers`` and ``rho``): its controls, final time,
    multipliers and penalty, rolled out from this scenario's start."""
    n = n_dof(scen)
    s = rollout(start_state(scen), sol.s[0, 3 * n], sol.v, scen.N)
    return given_start(WarmStart(s, sol.v, sol.multipliers, jnp.asarray(sol.rho, s.dtype)))


def given_start(warm: WarmStart) -> Start:
    """A ``WarmStart`` used as it is given (check it with ``warm_start_usable``)."""
    return Start(warm, FOUND, jnp.zeros((), bool))


def warm_start_usable(scen: Scenario, warm: WarmStart, opts: SolverOptions):
    """[] bool: whether the chosen method can start from ``warm``: its loop state before the
    first iteration (``driver.start``) has not stopped (``status.stopped_at_start``). Always for
    'al'; the interior point needs the start, or the same path slowed down
    (``ip.interior_start``), strictly inside every constraint. A previous optimum of a
    *different* scenario often is not (tighter friction, a cup moved outward: slowing a
    tilted-tray optimum down makes slip worse); the solve then falls back to the default start."""
    st = driver.state(driver.start(scen, warm.s, warm.v, warm.lam, warm.rho, opts), opts)
    return ~stopped_at_start(st.status, st.outer)


def fallback(usable, warm: Start, default: Callable[[], Start]) -> Start:
    """The start of a warm-started solve: ``warm`` where the method can start from it
    (``usable``, ``warm_start_usable`` or the host's reading of the same loop state), else the
    default start ``default()``, marked ``fell_back``. A host ``usable`` makes the default start
    only where it is needed; a traced one (jit, vmap) makes both and selects."""
    if not isinstance(usable, jax.core.Tracer):
        return warm if bool(usable) else default()._replace(fell_back=jnp.ones((), bool))
    cold = default()._replace(fell_back=jnp.ones((), bool))
    return jax.tree_util.tree_map(lambda w, c: jnp.where(usable, w, c).astype(jnp.result_type(c)), warm, cold)


def solve_start(scen: Scenario, opts: SolverOptions, init=None) -> Start:
    """The start of ``functional.solve_jax`` (traced): the default start (``init`` None), a
    ``WarmStart`` as given, or the warm start from a previous solution with the ``fallback``."""
    if init is None:
        return default_start(scen, opts)
    if isinstance(init, WarmStart):
        return given_start(init)
    warm = warm_start(scen, init)
    return fallback(warm_start_usable(scen, warm.warm, opts), warm, lambda: default_start(scen, opts))


def no_start_state(start: Start) -> SolverState:
    """The solver state of a solve that found no start: the start itself, stopped before its
    first iteration with the status of ``StartCheck.no_start_status``."""
    w = start.warm
    dtype = w.s.dtype
    zero = jnp.zeros((), jnp.int32)
    inf = jnp.asarray(jnp.inf, dtype)
    return SolverState(
        s=w.s, v=w.v, lam=w.lam, rho=jnp.asarray(w.rho, dtype), reg=jnp.zeros((), dtype), outer=zero, inner_total=zero,
        violation=inf, kkt=inf, status=start.check.no_start_status(), done=jnp.ones((), bool), stall=zero, still=zero,
    )


def or_no_start(start: Start, st: SolverState) -> SolverState:
    """``st`` (the state of the iterations from ``start``) where a start was found, else
    ``no_start_state(start)`` (traced: selected per field)."""
    raw = no_start_state(jax.lax.stop_gradient(start))
    found = start.check.feasible
    return jax.tree_util.tree_map(lambda a, b: jnp.where(found, a, b).astype(jnp.result_type(a)), st, raw)


def start_options(opts: SolverOptions) -> SolverOptions:
    """The options the default start reads, the others at their defaults: the key of its program,
    shared by solves with other tolerances, caps or methods."""
    base = SolverOptions()
    return dataclasses.replace(base, init_margin=opts.init_margin, init_margin_fraction=opts.init_margin_fraction,
                               al=dataclasses.replace(base.al, rho_init=opts.al.rho_init))


def compiled_default_start(scen: Scenario, opts: SolverOptions) -> tuple[Start, str, float]:
    """``default_start`` as the cached program ``init`` (host side): (start, the reason where no
    start was found, else '', compile seconds)."""
    exe, ct = cached("init", default_start, (start_options(opts),), scen, show=opts.verbose >= 1)
    start = exe(scen)
    reason = "" if bool(start.check.feasible) else start_failure(constraint_names(scen), start.check, opts)
    return start, reason, ct


__all__ = ["FOUND", "Start", "WarmStart", "compiled_default_start", "default_start", "fallback", "given_start",
           "no_start_state", "or_no_start", "solve_start", "start_options", "warm_start", "warm_start_usable"]
