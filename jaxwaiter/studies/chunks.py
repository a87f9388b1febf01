"""The compiled programs of a sweep on this process's devices: a chunk of cases in, one row per
case out (``ChunkSolver``); used by the sweep's own loop (``studies.sweep``) and by every cluster
worker (``studies.cluster``); the case pool (``studies.pool``) shares the case construction and
the rows.

A chunk of B cases is one compiled call: ``with_params`` under vmap builds the B scenarios and
checks them (``batched_scenarios``), the batch is split over the local devices
(``jax.shard_map`` on a one-axis mesh) and each device solves its block with ``jax.vmap`` or
``jax.lax.map`` of ``solve_jax``, or, on one CPU device, case by case through the compiled
``jaxwaiter.solve`` (``default_batching``).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from .. import _cache
from ..errors import ScenarioError, field_error
from ..layout import ConstraintLayout
from ..problem import constraint_names
from ..scenario.scenario import Scenario, scenario_valid
from ..solver.functional import solve_jax
from ..solver.options import SolverOptions
from ..solver.reason import iteration_cap_reason
from ..solver.solve import solve
from ..solver.status import Status
from .params import with_params


def dominant_active(margins: np.ndarray, jerk: np.ndarray, names: list[str], tol: float = 1e-4) -> str:
    """The constraint group (or 'jerk') active at the largest share of the nodes ('' if none)."""
    frac = ConstraintLayout.from_names(names).active_fractions(margins, tol)
    frac["jerk"] = float(np.mean(np.any(jerk > -tol, axis=1)))
    best = max(frac, key=frac.get)
    return best if frac[best] > 0 else ""


BATCHINGS = ("vmap", "map", "loop", "pool")
"""How a sweep batches its cases (``default_batching``; 'pool': ``studies.pool``)."""


def default_batching(devices=None) -> str:
    """'vmap' on accelerators (one wide batch per step); on CPUs 'loop' for one device (the
    cases one after another through the compiled ``jaxwaiter.solve``: XLA:CPU gains nothing
    from batching the solver's stage-wise work, and compiles the vmapped or lax.map-ped
    whole solver very slowly, > 10 min on 2 cores) and 'map' under ``shard_map`` for several."""
    devices = devices or jax.devices()
    if devices[0].platform != "cpu":
        return "vmap"
    return "loop" if len(devices) == 1 else "map"


SUMMARY_FIELDS = ("t_e", "status", "max_violation", "kkt", "stationarity", "complementarity", "node_margins", "jerk_margins",
            "terminal_residual")


def solution_summary(sol) -> dict:
    """What a sweep row needs of a solution."""
    return {**{f: getattr(sol, f) for f in SUMMARY_FIELDS}, "iterations": sol.inner_iterations}


def batched_solver(scen: Scenario, opts: SolverOptions, batch: int, devices=None, batching: str | None = None):
    """The compiled ``scenarios [B] -> summary [B]`` solver of a chunk, cached by the problem
    structure, the options and the chunk size only (not by which parameters vary: the whole
    batched scenario is the input), so every sweep of a structure shares one program.

    The batch is split over ``devices`` with ``jax.shard_map`` (one block of B / n_devices
    cases per device); each device runs its block with ``jax.vmap`` or ``jax.lax.map``."""
    devices = tuple(devices or jax.devices())
    batching = batching or default_batching(devices)
    if batching not in ("vmap", "map", "loop"):
        raise field_error("batching", batching, "'vmap', 'map' or 'loop'")
    mesh = jax.sharding.Mesh(np.array(devices), ("cases",))
    spec = jax.sharding.PartitionSpec("cases")
    shard = jax.sharding.NamedSharding(mesh, spec)

    def one(sc):
        sol = solve_jax(sc, opts)
        return solution_summary(sol)

    def local(sc_batch):
        if batching == "vmap":
            return jax.vmap(one)(sc_batch)
        return jax.lax.map(one, sc_batch)

    if batching == "loop":
        def fn(sc_batch):  # the host solver, compiled once per structure and shared with solve()
            rows = []
            for i in range(batch):
                rows.append(solution_summary(solve(jax.tree_util.tree_map(lambda x: x[i], sc_batch), options=opts)))
            return jax.tree_util.tree_map(lambda *xs: jnp.stack([jnp.asarray(x) for x in xs]), *rows)
    else:
        whole = local if len(devices) == 1 else jax.shard_map(local, mesh=mesh, in_specs=spec, out_specs=spec, check_vma=False)
        static = (opts, batch, devices, batching)

        def fn(sc_batch):  # compiled once per structure, held in the bounded program cache
            return _cache.call("sweep_batch", lambda sc, *_: whole(sc), static, sc_batch)
    return fn, shard


def _scenarios_and_validity(sc: Scenario, p: dict):
    case = with_params(sc, p)
    return case, scenario_valid(case)


def batched_scenarios(scen: Scenario, names: tuple):
    """``(scenario, params [B]) -> (scenarios [B], validity [B])``: ``with_params`` under vmap
    (a small program per name set, in the bounded program cache) and each case's
    ``scenario_valid`` (the loader's checks on the traced numbers)."""
    vm = jax.vmap(_scenarios_and_validity, in_axes=(None, 0))
    return lambda sc, p: _cache.call("sweep_cases", lambda s, q, _names: vm(s, q), (names,), sc, p)


class ChunkSolver:
    """The compiled programs of one sweep on this process's devices, turning a chunk of cases
    into rows (the driver's loop and every cluster worker use it)."""

    def __init__(self, scenario: Scenario, names: tuple, opts: SolverOptions, chunk: int, devices=None,
                 batching: str | None = None):
        devices = tuple(devices or jax.devices())
        self.scenario, self.names, self.opts = scenario, tuple(names), opts
        self.width = -(-int(chunk) // len(devices)) * len(devices)  # a multiple of the device count
        self.fn, self.shard = batched_solver(scenario, opts, self.width, devices, batching)
        self.make = batched_scenarios(scenario, self.names)
        self.cnames = constraint_names(scenario)

    def rows(self, lo: int, values: Mapping[str, Any]) -> list[dict]:
        """The rows of cases lo, lo + 1, ...: ``values`` name -> [n, ...] their parameters (n <= width)."""
        scenario, names, opts, cnames = self.scenario, self.names, self.opts, self.cnames
        values = {n: np.asarray(values[n]) for n in names}
        n = len(values[names[0]])
        idx = np.minimum(np.arange(self.width), n - 1)  # pad with the last case
        batch, valid = self.make(scenario, {k: jnp.asarray(v[idx]) for k, v in values.items()})
        valid = np.asarray(valid)
        if not valid.all():  # solve the base scenario in place of a case that fails the loader's checks
            batch = jax.tree_util.tree_map(
                lambda b, x: np.where(valid.reshape((-1,) + (1,) * (np.ndim(b) - 1)), b, np.broadcast_to(x, np.shape(b))),
                batch, scenario,
            )
        res = jax.device_get(self.fn(jax.device_put(batch, self.shard)))
        return [case_row(scenario, values, names, cnames, opts, j, res, j, bool(valid[j]), case=lo + j) for j in range(n)]


def case_row(scenario: Scenario, cases: dict, names: tuple, cnames: list, opts: SolverOptions, i: int, res: dict | None, j: int,
         valid: bool, reason: str | None = None, case: int | None = None) -> dict:
    """Row of case ``i`` from entry ``j`` of the summaries ``res`` (None or ignored where the
    case is not ``valid``); ``reason``: the solver's reason where known, else the iteration
    cap's reason for a MAX_ITERATIONS stop."""
    st = int(res["status"][j]) if valid else int(Status.INVALID)
    te = float(res["t_e"][j]) if valid else float("nan")
    good = valid and np.isfinite(te) and st != int(Status.NAN)
    if not valid:
        reason = case_reason(scenario, {n: cases[n][i] for n in names})
    elif reason is None:
        reason = (iteration_cap_reason({f: res[f][j] for f in SUMMARY_FIELDS}, cnames, scenario.robot.joint_names, opts)
                  if st == int(Status.MAX_ITERATIONS) else "")
    return {
        "case": i if case is None else case,
        **{n: np.asarray(cases[n][i]).tolist() for n in names},
        "t_e": te if good else None,
        "status": Status(st).name.lower(),
        "status_code": st,
        "max_violation": float(res["max_violation"][j]) if valid else float("nan"),
        "kkt": float(res["kkt"][j]) if valid else float("nan"),
        "iterations": int(res["iterations"][j]) if valid else 0,
        "active": dominant_active(np.asarray(res["node_margins"][j]), np.asarray(res["jerk_margins"][j]), cnames) if good else "",
        "reason": reason,
    }


def case_reason(scenario: Scenario, params: dict) -> str:
    """The scenario loader's message for a case that fails its checks."""
    try:
        with_params(scenario, params)
    except ScenarioError as err:
        return str(err)
    return "fails a check of the scenario loader"


__all__ = ["BATCHINGS", "ChunkSolver", "SUMMARY_FIELDS", "batched_scenarios", "batched_solver", "case_row", "case_reason",
           "default_batching", "dominant_active", "solution_summary"]
