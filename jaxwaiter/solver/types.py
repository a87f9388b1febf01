"""Types shared by the solver methods, the polish, the post-processing and the sensitivities.

Shapes as in ``jaxwaiter.problem``: S [N+1, ns] (ns = 3n+1), V [N, n]; m node rows, 2n jerk rows
per interval, 3n terminal equalities.
"""

from __future__ import annotations

from typing import Any, NamedTuple


class Multipliers(NamedTuple):
    """Lagrange multipliers: ``node`` [N+1, m] (>= 0), ``interval`` [N, 2n] (>= 0),
    ``terminal`` [3n] (free sign)."""

    node: Any
    interval: Any
    terminal: Any


class Constraints(NamedTuple):
    """Constraint values (<= 0 inequalities, == 0 terminal) at an iterate."""

    node: Any
    interval: Any
    terminal: Any


class SolverState(NamedTuple):
    """The iterate and bookkeeping of the outer loop."""

    s: Any
    v: Any
    lam: Multipliers
    rho: Any
    reg: Any
    outer: Any
    inner_total: Any
    violation: Any
    kkt: Any
    status: Any
    done: Any
    stall: Any
    still: Any


__all__ = ["Constraints", "Multipliers", "SolverState"]
