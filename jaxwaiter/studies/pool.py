"""Continuous batching: a pool of lanes over a queue of cases.

Under ``jax.vmap`` a batch of solves iterates until its slowest case stops, so a batch costs
its worst case's iterations. The pool instead holds ``lanes`` cases at a time on one device
and runs the solver loop (``solver.driver``: start, iterations, result) in pieces of
``chunk_iterations`` iterations; after each piece the host reads which lanes stopped
(converged, infeasible, NaN, stuck, or at the iteration cap), post-processes those lanes,
hands their rows on, and puts the next cases of the queue into them. Four programs, compiled
once per problem structure, lane count and options (``solver.programs``: in memory, on disk,
and in JAX's persistent cache):

- ``start``: scenarios [L] -> lane states [L] (the default initial guess and the loop's start;
  a case without a start is stopped at once, as ``jaxwaiter.solve`` does: INFEASIBLE with the
  certificate of ``solver.feasibility``, else MAX_ITERATIONS);
- ``iterations``: lane states [L], k -> lane states [L] after up to k more iterations each
  (lanes that stopped stay as they are);
- ``refill``: lane states [L], fresh states [L], source [L], mask [L] -> the lanes where
  ``mask`` replaced by the fresh states at ``source`` (``jnp.where`` on the lane mask);
- ``harvest``: lane states [L], lanes [P] -> the post-processed summaries of P lanes.

Every lane runs the iterations of the single-case solver on its own numbers, so a case's row
is that of ``jaxwaiter.solve`` (same status and reason; ``t_e`` equal to round-off): a lane
never waits for another one, and a stopped lane is harvested within one piece.
"""

from __future__ import annotations

import collections
import dataclasses
from collections.abc import Iterator
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ..errors import field_error
from ..problem import constraint_names
from ..scenario.scenario import Scenario
from ..solver import driver
from ..solver.options import SolverOptions
from ..solver.postprocess import postprocess
from ..solver.programs import cached
from ..solver.reason import report, start_failure
from ..solver.start import default_start, or_no_start
from ..solver.types import SolverState
from .chunks import batched_scenarios

SUMMARY = ("t_e", "status", "max_violation", "kkt", "stationarity", "complementarity", "node_margins", "jerk_margins",
           "terminal_residual", "iterations")
"""Fields of a harvested lane's summary (those of a sweep row)."""


class Lanes(NamedTuple):
    """The pool's state on the device, every leaf with a leading lane axis [L]."""

    scen: Any
    """The lanes' scenarios."""
    carry: Any
    """The solver loop's state of each lane (``driver.start``)."""
    check: Any
    """[L] whether the initial guess found a start, and why not (``solver.feasibility.StartCheck``)."""


class Harvest(NamedTuple):
    """Rows of cases that stopped, handed on by ``CasePool.run``."""

    cases: np.ndarray
    """[P] case indices (into the queue's parameter arrays)."""
    summary: dict | None
    """Field -> [P, ...] host arrays (``SUMMARY``), the final status; None for invalid cases."""
    valid: np.ndarray
    """[P] bool: False where the case failed the scenario loader's checks (not solved)."""
    reasons: list
    """[P] why each case stopped where it did not converge ('' otherwise)."""


@dataclasses.dataclass
class PoolStats:
    """What a pool run did (host-side counters)."""

    compile_seconds: float = 0.0
    """Time spent compiling or loading the pool's programs."""
    pieces: int = 0
    """Calls of the iterations program."""
    lane_iterations: int = 0
    """Iterations the lanes' cases used, summed over cases."""
    slot_iterations: int = 0
    """Iteration slots the pool ran (lanes x iterations per piece x pieces); the ratio of
    ``lane_iterations`` to it is the pool's utilisation."""

    @property
    def utilisation(self) -> float:
        """Share of the run's iteration slots that advanced a case."""
        return self.lane_iterations / self.slot_iterations if self.slot_iterations else 0.0


def _with_state(carry, st: SolverState, opts: SolverOptions):
    """``carry`` with its current iterate replaced by ``st`` (and, for 'ip', its best one)."""
    if opts.method == "al":
        return st
    return carry._replace(st=st, best=st)


def _start_one(scen: Scenario, opts: SolverOptions):
    """One lane's start: the default start and the loop state before the first iteration;
    where it found no start, the start itself, stopped after no iteration
    (``start.no_start_state``, the state ``jaxwaiter.solve`` post-processes then)."""
    start = default_start(scen, opts)
    carry = driver.start(scen, *start.warm, opts)
    return _with_state(carry, or_no_start(start, driver.state(carry, opts)), opts), start.check


def _start(scen_b, opts: SolverOptions) -> Lanes:
    carry, check = jax.vmap(lambda sc: _start_one(sc, opts))(scen_b)
    return Lanes(scen_b, carry, check)


def _iterations(lanes: Lanes, k, opts: SolverOptions) -> Lanes:
    def one(sc, carry):
        return driver.iterations(sc, carry, driver.state(carry, opts).outer + k, opts)

    return lanes._replace(carry=jax.vmap(one)(lanes.scen, lanes.carry))


def _refill(lanes: Lanes, fresh: Lanes, source, mask) -> Lanes:
    def pick(old, new):
        new = new[source]
        return jnp.where(mask.reshape((-1,) + (1,) * (old.ndim - 1)), new, old)

    return jax.tree_util.tree_map(pick, lanes, fresh)


def _harvest(lanes: Lanes, idx, opts: SolverOptions) -> dict:
    sub = jax.tree_util.tree_map(lambda x: x[idx], lanes)

    def one(sc, carry):
        st = driver.result(carry, opts)
        post = postprocess(sc, st, opts.fine_factor)
        out = {f: post[f] for f in SUMMARY if f in post}
        out.update(status=st.status, iterations=st.inner_total, kkt=jnp.maximum(post["stationarity"], post["complementarity"]))
        return out

    out = jax.vmap(one)(sub.scen, sub.carry)
    out.update(check=sub.check)
    return out


def _stops(lanes: Lanes, opts: SolverOptions):
    st = driver.state(lanes.carry, opts)
    return st.done, st.outer


class CasePool:
    """A pool of ``lanes`` solver lanes over a queue of cases of one scenario structure.

    Args:
      scenario: the base scenario (every case shares its structure).
      params: parameter name -> [C, ...] values of the cases (``studies.params`` names).
      options: ``SolverOptions`` of every case; each case stops at its own iteration cap
        (``ip.max_iterations``, or ``al.max_outer`` for 'al').
      lanes: cases solved at once.
      chunk_iterations: iterations per call of the iterations program (a stopped lane waits
        at most this many iterations for its refill; fewer means more host round trips).
      harvest_size: lanes post-processed per harvest call (default: a quarter of the lanes,
        at least 8, at most all).
      device: where the lanes live (default: JAX's default device).
    """

    def __init__(self, scenario: Scenario, params: dict, options: SolverOptions | None = None, *, lanes: int = 64,
                 chunk_iterations: int = 8, harvest_size: int | None = None, device=None):
        if int(lanes) < 1:
            raise field_error("lanes", lanes, "a positive integer (cases solved at once)")
        if int(chunk_iterations) < 1:
            raise field_error("chunk_iterations", chunk_iterations, "a positive integer (iterations per program call)")
        if harvest_size is not None and int(harvest_size) < 1:
            raise field_error("harvest_size", harvest_size, "a positive integer (lanes post-processed per call)")
        self.scenario = scenario
        self.params = {k: np.asarray(v) for k, v in params.items()}
        self.names = tuple(self.params)
        self.opts = dataclasses.replace(options or SolverOptions(), verbose=0)
        self.lanes = int(lanes)
        self.k = int(chunk_iterations)
        self.harvest_size = min(self.lanes, int(harvest_size) if harvest_size else max(8, -(-self.lanes // 4)))
        self.device = device
        self.cap = driver.max_iterations(self.opts)
        self.stats = PoolStats()
        self._cnames = constraint_names(scenario)

    def _program(self, name: str, fn, static: tuple, *args):
        exe, seconds = cached(f"pool_{name}", fn, static, *args)
        self.stats.compile_seconds += seconds
        return exe

    def _fresh(self, ids: list) -> tuple[Lanes, np.ndarray]:
        """Start states of the cases ``ids`` (at most ``lanes``; padded with the first) and
        their validity."""
        pos = np.minimum(np.arange(self.lanes), len(ids) - 1)
        sel = np.asarray(ids)[pos]
        p = {n: jnp.asarray(self.params[n][sel]) for n in self.names}
        if self.device is not None:
            p = jax.device_put(p, self.device)
        scen_b, valid = batched_scenarios(self.scenario, self.names)(self.scenario, p)
        start = self._program("start", _start, (self.opts,), scen_b)
        return start(scen_b), np.asarray(valid)[: len(ids)]

    def _rows(self, out: dict, cases: list) -> Harvest:
        """Final statuses and reasons of harvested lanes (as ``jaxwaiter.solve`` reports them)."""
        summary = {f: np.array(out[f][: len(cases)]) for f in SUMMARY}
        reasons = []
        for j in range(len(cases)):
            reason = ""
            started = bool(out["check"].feasible[j])
            if not started:
                reason = start_failure(self._cnames, jax.tree_util.tree_map(lambda a: a[j], out["check"]), self.opts)
            post = {f: summary[f][j] for f in SUMMARY}
            status, reason = report(int(summary["status"][j]), post, self._cnames, self.scenario.robot.joint_names,
                                    self.opts, reason, started=started, iterations=int(summary["iterations"][j]))
            summary["status"][j] = status
            reasons.append(reason)
        return Harvest(np.asarray(cases), summary, np.ones(len(cases), bool), reasons)

    def run(self, cases=None) -> Iterator[Harvest]:
        """Solve the cases ``cases`` (indices into ``params``; default all), in this order;
        yields a ``Harvest`` whenever cases stopped (invalid cases at once, unsolved)."""
        n_all = len(next(iter(self.params.values())))
        queue = collections.deque(range(n_all) if cases is None else [int(c) for c in cases])
        L = self.lanes
        lane_case = np.full(L, -1)
        lanes: Lanes | None = None
        refill = steps = harvest = None
        while True:
            # fill the free lanes from the queue (invalid cases are answered at once)
            free = list(np.flatnonzero(lane_case < 0))
            while free and queue:
                ids = [queue.popleft() for _ in range(min(len(free), len(queue)))]
                fresh, valid = self._fresh(ids)
                bad = [c for c, ok in zip(ids, valid) if not ok]
                if bad:
                    yield Harvest(np.asarray(bad), None, np.zeros(len(bad), bool), [""] * len(bad))
                good = [j for j, ok in enumerate(valid) if ok]
                if not good:
                    continue
                if lanes is None:  # the first fill: the unused lanes hold padding, never harvested
                    lanes = fresh
                use = free[: len(good)]
                src = np.zeros(L, np.int32)
                mask = np.zeros(L, bool)
                src[use], mask[use] = good, True
                refill = refill or self._program("refill", _refill, (), lanes, fresh, src, mask)
                lanes = refill(lanes, fresh, src, mask)
                for lane, j in zip(use, good):
                    lane_case[lane] = ids[j]
                free = free[len(good):]
            if lanes is None or not (lane_case >= 0).any():
                return
            # a piece of iterations, then harvest what stopped
            k = np.asarray(self.k, np.int32)
            steps = steps or self._program("iterations", _iterations, (self.opts,), lanes, k)
            lanes = steps(lanes, k)
            done, outer = jax.device_get(_stops(lanes, self.opts))
            self.stats.pieces += 1
            self.stats.slot_iterations += L * self.k
            stopped = np.flatnonzero((lane_case >= 0) & (done | (outer >= self.cap)))
            for lo in range(0, len(stopped), self.harvest_size):
                part = stopped[lo: lo + self.harvest_size]
                idx = np.concatenate([part, np.full(self.harvest_size - len(part), part[0])]).astype(np.int32)
                harvest = harvest or self._program("harvest", _harvest, (self.opts,), lanes, idx)
                out = jax.device_get(harvest(lanes, idx))
                yield self._rows(out, [int(lane_case[i]) for i in part])
                self.stats.lane_iterations += int(np.sum(outer[part]))
                lane_case[part] = -1


def solve_pool(scenario: Scenario, params: dict, options: SolverOptions | None = None, **kwargs) -> list[Harvest]:
    """All cases of ``params`` through a ``CasePool`` (keyword arguments as ``CasePool``);
    returns the harvests in the order the cases stopped."""
    return list(CasePool(scenario, params, options, **kwargs).run())


__all__ = ["SUMMARY", "CasePool", "Harvest", "Lanes", "PoolStats", "solve_pool"]
