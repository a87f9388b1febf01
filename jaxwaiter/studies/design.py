"""Tray-layout design: cup positions that minimise the optimal time, by gradient.

    min_P  t_e*(P)   subject to   every footprint inside the tray (an edge margin),
                                  |P_i - P_j| >= min_distance for every pair of cups

t_e*(P) is the optimum of the waiter problem for cup positions P [k, 2] (tray frame E); its
gradient comes through the optimality conditions (``solver.sensitivity``), one solve and one
KKT solve per design step. The step is optax's Adam followed by a projection onto the
admissible layouts (clip to the tray, then push overlapping pairs apart symmetrically, a few
alternating rounds), i.e. projected gradient descent. Each solve warm-starts from the last.
The best admissible layout whose solve converged is returned, with t_e before and after.

Optionally (``try_orders=True``) every permutation of the cups over the initial positions is
solved first and the best order is the design's starting point (cups that differ in mass,
height or friction are not interchangeable).
"""

from __future__ import annotations

import dataclasses
import itertools
import time
from typing import Any

import jax.numpy as jnp
import numpy as np

from .._pytree import replace
from ..errors import field_error
from ..scenario.scenario import Scenario
from ..solver.options import SolverOptions
from ..solver.programs import enable_persistent_cache
from ..solver.status import Status
from .sensitivities import optimal_time_gradient


@dataclasses.dataclass(frozen=True)
class LayoutOptions:
    """Options of ``design_layout`` (every field has a default)."""

    steps: int = 25
    """Projected-gradient steps."""
    learning_rate: float = 0.01
    """Adam step size (m per step, roughly)."""
    min_distance: float | None = None
    """Smallest distance between two footprint centres (m); default: the two footprint radii
    plus ``clearance``."""
    clearance: float = 0.01
    """Gap between two footprints when min_distance is None (m)."""
    edge_margin: float | None = None
    """Distance of a footprint centre from the tray edge (m); default: its footprint radius."""
    try_orders: bool = False
    """Also try every permutation of the cups over the start positions (k! solves)."""
    tol: float = 1e-5
    """Stop when t_e improved by less than this (relative) over 3 steps."""
    verbose: bool = False
    """Print a line per step."""


@dataclasses.dataclass(frozen=True)
class LayoutResult:
    """What ``design_layout`` found."""

    positions_before: np.ndarray
    """[k, 2] start layout (m, frame E)."""
    positions: np.ndarray
    """[k, 2] designed layout (m, frame E)."""
    t_e_before: float
    """Optimal time of the start layout (s)."""
    t_e: float
    """Optimal time of the designed layout (s)."""
    scenario: Scenario
    """The scenario with the designed layout."""
    solution: Any
    """``Solution`` of the designed layout."""
    history: list
    """Per step: dict(step, t_e, status, positions, grad)."""
    seconds: float
    """Wall time (s)."""


def project_layout(p: np.ndarray, box_lo: np.ndarray, box_hi: np.ndarray, min_distance: float, rounds: int = 50) -> np.ndarray:
    """Project cup positions [k, 2] onto {inside the box [k, 2] bounds, pairwise >= min_distance}
    (alternating projections; exact for one cup, for two cups away from the corners)."""
    p = np.clip(np.asarray(p, dtype=float), box_lo, box_hi)
    k = len(p)
    for _ in range(rounds):
        moved = False
        for i, j in itertools.combinations(range(k), 2):
            d = p[j] - p[i]
            dist = float(np.linalg.norm(d))
            if dist < min_distance - 1e-12:
                u = d / dist if dist > 1e-12 else np.array([0.0, 1.0])
                push = 0.5 * (min_distance - dist) * u
                p[i] -= push
                p[j] += push
                moved = True
        p = np.clip(p, box_lo, box_hi)
        if not moved:
            break
    return p


def layout_feasible(p, box_lo, box_hi, min_distance, tol=1e-9) -> bool:
    """True if the layout [k, 2] is inside the box and its cups are min_distance apart."""
    p = np.asarray(p)
    if np.any(p < box_lo - tol) or np.any(p > box_hi + tol):
        return False
    return all(np.linalg.norm(p[i] - p[j]) >= min_distance - 1e-7 for i, j in itertools.combinations(range(len(p)), 2))


def _bounds(scen: Scenario, opts: LayoutOptions):
    r0 = np.asarray(scen.cups.footprint_radius, dtype=float)
    ext = np.asarray(scen.tray_extent, dtype=float)
    margin = r0 if opts.edge_margin is None else np.full_like(r0, opts.edge_margin)
    lo = np.stack([ext[0] + margin, ext[2] + margin], axis=1)
    hi = np.stack([ext[1] - margin, ext[3] - margin], axis=1)
    if np.any(lo > hi):
        raise field_error("edge_margin", float(np.max(margin)), f"a margin that leaves room on the tray {ext.tolist()}")
    dmin = opts.min_distance if opts.min_distance is not None else float(2 * np.max(r0) + opts.clearance) if len(r0) > 1 else 0.0
    return lo, hi, dmin


def design_layout(
    scenario: Scenario, *, options: LayoutOptions | None = None, solver_options: SolverOptions | None = None
) -> LayoutResult:
    """Cup positions that minimise the optimal time (module doc)."""
    import optax

    enable_persistent_cache()
    opts = options or LayoutOptions()
    sopts = solver_options or SolverOptions()
    if scenario.n_cups == 0:
        raise field_error("cups", 0, "a scenario with at least one cup")
    lo, hi, dmin = _bounds(scenario, opts)
    p0 = np.asarray(scenario.cups.position, dtype=float)
    t_start = time.perf_counter()

    def evaluate(p, init=None):
        sc = replace(scenario, cups=replace(scenario.cups, position=jnp.asarray(p)))
        sol, g = optimal_time_gradient(sc, sopts, init)
        return float(sol.t_e), sol, np.asarray(g.cups.position)

    good = (int(Status.CONVERGED), int(Status.ACCEPTABLE))
    t_before, sol, g = evaluate(p0)
    if int(sol.status) not in good:
        raise field_error("scenario", scenario.name, f"a scenario whose start layout solves (status {Status(int(sol.status)).name})")
    start = p0
    if opts.try_orders and scenario.n_cups > 1:
        best = (t_before, p0, sol, g)
        for perm in itertools.permutations(range(scenario.n_cups)):
            if list(perm) == list(range(scenario.n_cups)):
                continue
            pp = p0[list(perm)]
            t, s_, g_ = evaluate(pp, sol)
            if int(s_.status) in good and t < best[0]:
                best = (t, pp, s_, g_)
        _, start, sol, g = best
    p = project_layout(start, lo, hi, dmin)
    t, sol, g = evaluate(p, sol)
    history = [dict(step=0, t_e=t, status=int(sol.status), positions=p.tolist(), grad=g.tolist())]
    best_t, best_p, best_sol = (t, p, sol) if int(sol.status) in good else (np.inf, p, sol)
    opt = optax.adam(opts.learning_rate)
    state = opt.init(jnp.asarray(p))
    for step in range(1, opts.steps + 1):
        upd, state = opt.update(jnp.asarray(g), state)
        p = project_layout(np.asarray(p) + np.asarray(upd), lo, hi, dmin)
        t, sol_new, g_new = evaluate(p, sol if int(sol.status) in good else None)
        history.append(dict(step=step, t_e=t, status=int(sol_new.status), positions=p.tolist(), grad=g_new.tolist()))
        if opts.verbose:
            print(f"  design step {step:3d}  t_e {t:.6f} s  status {Status(int(sol_new.status)).name.lower():<12} positions {np.round(p, 4).tolist()}", flush=True)
        if int(sol_new.status) in good:
            sol, g = sol_new, g_new
            if t < best_t:
                best_t, best_p, best_sol = t, p.copy(), sol_new
        else:
            g = np.zeros_like(g)  # do not follow a failed solve; Adam's momentum carries on
        if step >= 4:
            recent = [h["t_e"] for h in history[-4:]]
            if max(recent) - min(recent) <= opts.tol * best_t:
                break
    designed = replace(scenario, cups=replace(scenario.cups, position=jnp.asarray(best_p)))
    return LayoutResult(
        positions_before=p0, positions=np.asarray(best_p), t_e_before=t_before, t_e=float(best_t),
        scenario=designed, solution=best_sol, history=history, seconds=time.perf_counter() - t_start,
    )


__all__ = ["LayoutOptions", "LayoutResult", "design_layout", "layout_feasible", "project_layout"]
