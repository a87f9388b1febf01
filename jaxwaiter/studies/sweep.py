"""Parameter sweeps: one jit-compiled, vmapped, sharded solve per chunk of cases.

``sweep(scenario, mu0=np.linspace(0.2, 1.0, 32))`` solves one optimal motion per case. Cases
are the Cartesian product of the axes (``product=True``) or the axes zipped (all of one
length). Parameter names are those of ``studies.params`` (``mu0``, ``x.cup1``, ``position.cup2``,
``qd_max_scale``, ...).

Execution: the cases are cut into chunks of ``chunk_size`` (a multiple of the number of
devices); a chunk is one compiled call that splits its batch over all local devices
(``jax.shard_map`` on a one-axis mesh), and each device solves its block with
``jax.vmap(solve_jax)`` (GPUs) or ``jax.lax.map`` (several CPU devices), so the same code runs
on one GPU, several GPUs or JAX's multi-host runtime. On a single CPU device the chunk's cases
go one by one through the compiled ``jaxwaiter.solve`` ('loop', see ``default_batching``);
``batching='pool'`` keeps ``chunk_size`` lanes busy over the queue of cases instead
(``studies.pool``: a lane takes the next case as soon as its own stops). The last chunk is padded with copies of its
last case, so every chunk reuses one compiled program. A case that fails (infeasible, NaN)
carries its status in its row and does not spoil the rest of its batch: the solver keeps the
last finite iterate per case and vmap keeps cases apart. A case whose numbers fail the scenario
loader's checks (a footprint off the tray, overlapping cups, mu0 or a mass <= 0, a limit <= 0;
``scenario.value_checks``) is not solved: its row has status ``invalid`` and the loader's
message in ``reason``; a case stopped at the iteration cap says why in ``reason`` too.

On disk (``out=DIR``): ``DIR/sweep.json`` (scenario, axes, options: what the sweep is) and
``DIR/rows.jsonl`` (one JSON row per case, appended chunk by chunk and flushed; ``studies.rows``).
A rerun with the same arguments reads what is there and solves only the chunks with missing
cases, so an interrupted sweep loses at most the chunks in flight; a rerun with other arguments
is refused.

On a cluster (``cluster="local" | "auto" | "ray://HOST:PORT"``, ``studies.cluster``): Ray
workers solve the chunks, each with the compiled programs of ``ChunkSolver`` on its own
devices, and this process writes their rows as above.
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import time
from collections.abc import Mapping
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from .. import _cache
from .. import progress as progress_lines
from ..errors import ScenarioError, field_error
from ..problem import constraint_names
from ..scenario.scenario import Scenario, scenario_valid
from ..solver.functional import solve_jax
from ..solver.options import SolverOptions
from ..solver.reason import iteration_cap_reason
from ..solver.programs import enable_persistent_cache
from ..solver.status import Status
from .params import check_names, parameter_shape, with_params
from .rows import RowStore


@dataclasses.dataclass(frozen=True)
class SweepResult:
    """The rows of a sweep, one per case (numpy arrays with a leading case axis)."""

    params: dict
    """name -> [B, ...] parameter values of each case."""
    t_e: np.ndarray
    """[B] optimal final time (s); NaN where the case failed."""
    status: np.ndarray
    """[B] ``Status`` code of each case."""
    max_violation: np.ndarray
    """[B] largest normalised violation at the nodes."""
    kkt: np.ndarray
    """[B] KKT residual."""
    iterations: np.ndarray
    """[B] Newton steps."""
    active: list
    """[B] name of the constraint group active at most nodes (e.g. 'slip'), '' if none."""
    rows: list
    """The rows as dicts (what rows.jsonl holds)."""
    seconds: float = 0.0
    """Wall time of the solves in this call (s)."""

    @property
    def n_cases(self) -> int:
        """Number of cases."""
        return len(self.t_e)

    @property
    def ok(self) -> np.ndarray:
        """[B] True where the case converged or stopped acceptable."""
        return np.isin(self.status, [int(Status.CONVERGED), int(Status.ACCEPTABLE)])

    def table(self) -> str:
        """The rows as an aligned text table."""
        names = list(self.params)
        head = "".join(f"{n:>14}" for n in names) + f"{'t_e [s]':>12}{'status':>12}{'violation':>11}{'active':>10}"
        lines = [head]
        for i in range(self.n_cases):
            vals = "".join(f"{_fmt(self.params[n][i]):>14}" for n in names)
            lines.append(
                vals + f"{self.t_e[i]:>12.6f}{Status(int(self.status[i])).name.lower():>12}"
                f"{self.max_violation[i]:>11.1e}{self.active[i]:>10}"
            )
        return "\n".join(lines)


def _fmt(x) -> str:
    a = np.asarray(x)
    return f"{float(a):.4g}" if a.ndim == 0 else ",".join(f"{float(v):.4g}" for v in a)


def make_cases(axes: Mapping[str, Any], product: bool = True) -> dict[str, np.ndarray]:
    """name -> [B, ...] values: the Cartesian product of the axes, or the axes zipped."""
    cols = {}
    for name, vals in axes.items():
        a = np.asarray(vals, dtype=float)
        shp = parameter_shape(name)
        if a.ndim == len(shp):
            a = a[None]
        if a.shape[1:] != shp or a.shape[0] == 0:
            raise field_error(f"sweep axis {name}", list(a.shape), f"an array of shape [B{', ' + str(shp[0]) if shp else ''}] with B >= 1")
        cols[name] = a
    if not cols:
        raise field_error("sweep axes", "{}", "at least one parameter axis, e.g. mu0=[0.3, 0.5]")
    if product:
        idx = list(itertools.product(*[range(len(v)) for v in cols.values()]))
        return {n: np.stack([cols[n][ix[j]] for ix in idx]) for j, n in enumerate(cols)}
    lengths = {n: len(v) for n, v in cols.items()}
    if len(set(lengths.values())) != 1:
        raise field_error("sweep axes", lengths, "axes of one length when product=False")
    return cols


def _dominant_active(margins: np.ndarray, jerk: np.ndarray, names: list[str], tol: float = 1e-4) -> str:
    groups: dict[str, list[int]] = {}
    for i, nm in enumerate(names):
        groups.setdefault(nm.split(":")[0], []).append(i)
    frac = {g: float(np.mean(np.any(margins[:, ix] > -tol, axis=1))) for g, ix in groups.items()}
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


_SUMMARY = ("t_e", "status", "max_violation", "kkt", "stationarity", "complementarity", "node_margins", "jerk_margins",
            "terminal_residual")


def _summary(sol) -> dict:
    """What a sweep row needs of a solution."""
    return {**{f: getattr(sol, f) for f in _SUMMARY}, "iterations": sol.inner_iterations}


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
        return _summary(sol)

    def local(sc_batch):
        if batching == "vmap":
            return jax.vmap(one)(sc_batch)
        return jax.lax.map(one, sc_batch)

    if batching == "loop":
        from ..solver.solve import solve

        def fn(sc_batch):  # the host solver, compiled once per structure and shared with solve()
            rows = []
            for i in range(batch):
                rows.append(_summary(solve(jax.tree_util.tree_map(lambda x: x[i], sc_batch), options=opts)))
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


def _fingerprint(scen: Scenario, cases: dict, opts: SolverOptions) -> str:
    from ..scenario.scenario import scenario_to_dict

    blob = json.dumps(
        {"scenario": scenario_to_dict(scen), "N": scen.N, "pf": scen.path_following,
         "cases": {k: np.asarray(v).tolist() for k, v in cases.items()}, "options": repr(opts)},
        sort_keys=True,
    )
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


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
        return [_row(scenario, values, names, cnames, opts, j, res, j, bool(valid[j]), case=lo + j) for j in range(n)]


def sweep(
    scenario: Scenario,
    params: Mapping[str, Any] | None = None,
    /,
    *,
    product: bool = True,
    out: str | None = None,
    chunk_size: int = 64,
    options: SolverOptions | None = None,
    devices=None,
    batching: str | None = None,
    progress: bool = True,
    cluster=None,
    **axes: Any,
) -> SweepResult:
    """Solve one optimal motion per case (module doc).

    Args:
      scenario: the base scenario; every case shares its structure.
      params / axes: parameter name -> values (``studies.params``), e.g. ``mu0=[0.3, 0.5]`` or
        ``{"position.cup1": [[0.2, 0.0], [0.1, 0.0]]}``.
      product: Cartesian product of the axes (True) or zipped (False).
      out: directory for ``sweep.json`` and ``rows.jsonl`` (resumable); None keeps it in memory.
      chunk_size: cases per compiled batch (rounded up to a multiple of the device count).
      options: ``SolverOptions`` for every case.
      devices: the devices to shard over (default: all local devices; not with ``cluster``).
      batching: 'vmap', 'map' or 'loop' per device (default: ``default_batching``, on each
        worker), or 'pool': ``chunk_size`` lanes on the first device over the queue of cases,
        a lane taking the next case as soon as its own stops (``studies.pool``; not with
        ``cluster``).
      progress: progress lines (``jaxwaiter.progress``: on a terminal, or with
        JAXWAITER_PROGRESS=on) after every chunk.
      cluster: None (this process) or a Ray cluster that solves the chunks (``studies.cluster``,
        the ``jaxwaiter[cluster]`` extra): ``"local"``, ``"auto"``, ``"ray://HOST:PORT"``,
        ``"HOST:PORT"`` or a ``ClusterOptions``. Rows still go to ``out`` from this process.
    """
    if cluster is not None:
        from .cluster import cluster_options, import_ray

        cluster = cluster_options(cluster)
        import_ray()
    enable_persistent_cache()
    if batching not in (None, *BATCHINGS):
        raise field_error("batching", batching, " or ".join(repr(b) for b in BATCHINGS))
    opts = options or SolverOptions()
    axes = {**(params or {}), **axes}
    check_names(scenario, axes)
    cases = make_cases(axes, product)
    names = tuple(cases)
    B = len(next(iter(cases.values())))
    chunk = min(max(1, int(chunk_size)), B)
    if cluster is None:
        devices = tuple(devices or jax.devices())
        chunk = -(-chunk // len(devices)) * len(devices)
    elif devices is not None:
        raise field_error("devices", devices, "None with cluster= (each worker uses its own devices)")
    elif batching == "pool":
        raise field_error("batching", batching, "'vmap', 'map' or 'loop' with cluster= (the pool runs in one process)")
    n_chunks = -(-B // chunk)
    meta = {"scenario": scenario.name, "source": scenario.source, "parameters": list(names), "n_cases": B,
            "product": product, "chunk_size": chunk, "fingerprint": _fingerprint(scenario, cases, opts)}
    store = RowStore(out, meta)
    todo = [(c * chunk, min(B, (c + 1) * chunk)) for c in range(n_chunks) if store.missing(c * chunk, min(B, (c + 1) * chunk))]
    bar = progress_lines.Counter("sweep", B, B - sum(hi - lo for lo, hi in todo), show=progress)
    t_start = time.perf_counter()
    if todo and cluster is not None:
        from .cluster import solve_on_cluster

        solve_on_cluster(cluster, scenario, cases, opts, chunk, todo, store, bar, batching)
    elif todo and batching == "pool":  # continuous batching: chunk-size lanes over the queue of missing cases
        from .pool import CasePool

        cnames = constraint_names(scenario)
        pool = CasePool(scenario, cases, opts, lanes=chunk, device=devices[0])
        for h in pool.run([i for i in range(B) if store.missing(i, i + 1)]):
            store.add([_row(scenario, cases, names, cnames, opts, int(i), h.summary, j, bool(h.valid[j]), h.reasons[j])
                       for j, i in enumerate(h.cases)])
            bar.advance(len(h.cases))
    elif todo:
        solver = ChunkSolver(scenario, names, opts, chunk, devices, batching)
        for lo, hi in todo:
            store.add(solver.rows(lo, {n: cases[n][lo:hi] for n in names}))
            bar.advance(hi - lo)
    seconds = time.perf_counter() - t_start
    ordered = store.ordered(B)
    return SweepResult(
        params={n: np.asarray(cases[n]) for n in names},
        t_e=np.array([np.nan if r["t_e"] is None else r["t_e"] for r in ordered]),
        status=np.array([r["status_code"] for r in ordered]),
        max_violation=np.array([r["max_violation"] for r in ordered]),
        kkt=np.array([r["kkt"] for r in ordered]),
        iterations=np.array([r["iterations"] for r in ordered]),
        active=[r["active"] for r in ordered],
        rows=ordered,
        seconds=seconds,
    )


def _row(scenario: Scenario, cases: dict, names: tuple, cnames: list, opts: SolverOptions, i: int, res: dict | None, j: int,
         valid: bool, reason: str | None = None, case: int | None = None) -> dict:
    """Row of case ``i`` from entry ``j`` of the summaries ``res`` (None or ignored where the
    case is not ``valid``); ``reason``: the solver's reason where known, else the iteration
    cap's reason for a MAX_ITERATIONS stop."""
    st = int(res["status"][j]) if valid else int(Status.INVALID)
    te = float(res["t_e"][j]) if valid else float("nan")
    good = valid and np.isfinite(te) and st != int(Status.NAN)
    if not valid:
        reason = _case_reason(scenario, {n: cases[n][i] for n in names})
    elif reason is None:
        reason = (iteration_cap_reason({f: res[f][j] for f in _SUMMARY}, cnames, scenario.robot.joint_names, opts)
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
        "active": _dominant_active(np.asarray(res["node_margins"][j]), np.asarray(res["jerk_margins"][j]), cnames) if good else "",
        "reason": reason,
    }


def _case_reason(scenario: Scenario, params: dict) -> str:
    """The scenario loader's message for a case that fails its checks."""
    try:
        with_params(scenario, params)
    except ScenarioError as err:
        return str(err)
    return "fails a check of the scenario loader"


def parse_range(text: str, field: str) -> np.ndarray:
    """``'0.2:1.0:32'`` -> 32 values from 0.2 to 1.0; ``'0.3,0.5'`` -> a list; ``'0.5'`` -> one."""
    try:
        if ":" in text:
            a, b, n = text.split(":")
            if int(n) < 1:
                raise ValueError
            return np.linspace(float(a), float(b), int(n))
        return np.array([float(x) for x in text.split(",")])
    except ValueError:
        raise field_error(field, text, "START:STOP:COUNT (e.g. 0.2:1.0:32) or comma-separated numbers") from None


__all__ = ["ChunkSolver", "SweepResult", "batched_solver", "make_cases", "parse_range", "sweep"]
