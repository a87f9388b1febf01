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
go one by one through the compiled ``jaxwaiter.solve`` ('loop', see ``chunks.default_batching``);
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
workers solve the chunks, each with the compiled programs of ``chunks.ChunkSolver`` on its own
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
import numpy as np

from .. import progress as progress_lines
from ..errors import field_error
from ..problem import constraint_names
from ..scenario.scenario import Scenario, scenario_to_dict
from ..solver.options import SolverOptions
from ..solver.programs import enable_persistent_cache
from ..solver.status import Status
from .chunks import BATCHINGS, ChunkSolver, case_row
from .cluster import cluster_options, import_ray, solve_on_cluster
from .params import check_names, parameter_shape
from .pool import CasePool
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


def _fingerprint(scen: Scenario, cases: dict, opts: SolverOptions) -> str:
    blob = json.dumps(
        {"scenario": scenario_to_dict(scen), "N": scen.N, "pf": scen.path_following,
         "cases": {k: np.asarray(v).tolist() for k, v in cases.items()}, "options": repr(opts)},
        sort_keys=True,
    )
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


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
      batching: 'vmap', 'map' or 'loop' per device (default: ``chunks.default_batching``, on each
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
        solve_on_cluster(cluster, scenario, cases, opts, chunk, todo, store, bar, batching)
    elif todo and batching == "pool":  # continuous batching: chunk-size lanes over the queue of missing cases
        cnames = constraint_names(scenario)
        pool = CasePool(scenario, cases, opts, lanes=chunk, device=devices[0])
        for h in pool.run([i for i in range(B) if store.missing(i, i + 1)]):
            store.add([case_row(scenario, cases, names, cnames, opts, int(i), h.summary, j, bool(h.valid[j]), h.reasons[j])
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


__all__ = ["SweepResult", "make_cases", "parse_range", "sweep"]
