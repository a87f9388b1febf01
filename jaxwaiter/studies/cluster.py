"""Sweeps on a Ray cluster: the chunks of ``jaxwaiter.sweep`` solved by worker processes on
any number of machines (the ``jaxwaiter[cluster]`` extra installs Ray).

``sweep(scenario, mu0=..., out=DIR, cluster="auto")``. Each worker is a Ray actor that holds
the compiled programs of the sweep (``chunks.ChunkSolver``): it compiles once, through its own
machine's persistent compilation cache, and then solves chunk after chunk on its devices (one
GPU per GPU worker, ``num_gpus=1``; a CPU core per CPU worker). The driver, the process that
called ``sweep``, hands out one chunk per idle worker and writes the rows of every finished
chunk to its own ``DIR/rows.jsonl`` (``studies.rows``), so the fingerprint check and the resume
are those of a sweep in one process.

Faults: a worker that dies (its process killed, its machine lost) takes only its chunk in
flight with it; the chunk goes back to the queue and another worker (or a fresh one in its
place) solves it. Rows are keyed by case, so none is written twice. A chunk whose worker dies
``max_attempts`` times stops the sweep with an error; the rows solved so far stay on disk and a
rerun resumes. A driver killed mid-sweep takes its workers with it (Ray ends the actors of a
driver that is gone); a rerun with the same arguments solves the missing chunks only.

Addresses: ``"local"`` starts a Ray instance on this machine for the sweep (and stops it after);
``"auto"`` joins the cluster this machine belongs to (``ray start`` ran here); ``"HOST:PORT"``
joins the cluster whose head listens there (the GCS port, 6379 by default);
``"ray://HOST:PORT"`` connects through Ray Client (port 10001 by default). A process that is
already connected (``ray.init`` called before) uses that connection whatever the address.

Setting ``JAXWAITER_CLUSTER_FAIL_ONCE=PATH`` in the driver makes the first worker that creates
the file PATH exit on receiving its chunk (fault injection, to exercise the retry path).
"""

from __future__ import annotations

import collections
import dataclasses
import os
import socket
import sys
import time
from typing import Any, Mapping

import jax
import numpy as np

from ..errors import ClusterError, field_error
from ..solver.programs import enable_persistent_cache
from .chunks import ChunkSolver

ADDRESS_FORMS = "'local', 'auto', 'HOST:PORT' or 'ray://HOST:PORT'"


@dataclasses.dataclass(frozen=True)
class ClusterOptions:
    """Where and on how many workers a sweep runs on Ray."""

    address: str = "local"
    """'local', 'auto', 'HOST:PORT' (a head's GCS port) or 'ray://HOST:PORT' (Ray Client)."""
    gpu_workers: int | None = None
    """Workers with one GPU each; None: one per GPU of the cluster."""
    cpu_workers: int | None = None
    """Workers on CPUs only; None: one per ``cpus_per_worker`` CPUs when the cluster has no GPU, else 0."""
    cpus_per_worker: float = 1.0
    """CPU cores Ray reserves for each worker."""
    max_attempts: int = 3
    """Times a chunk is handed out before a sweep whose workers keep dying on it stops."""
    start_timeout: float = 600.0
    """Seconds to wait for a worker to start (placed and its programs set up) while none works."""
    connect_timeout: float = 5.0
    """Seconds to wait for the head to answer at HOST:PORT."""


def cluster_options(cluster: Any) -> ClusterOptions:
    """A ``ClusterOptions`` from an address string or a ``ClusterOptions`` (checked)."""
    opts = cluster if isinstance(cluster, ClusterOptions) else ClusterOptions(address=cluster) if isinstance(cluster, str) else None
    if opts is None:
        raise field_error("cluster", cluster, f"None, a ClusterOptions or an address: {ADDRESS_FORMS}", ClusterError)
    _host_port(opts.address)
    for name in ("gpu_workers", "cpu_workers"):
        v = getattr(opts, name)
        if v is not None and (not isinstance(v, int) or v < 0):
            raise field_error(f"cluster.{name}", v, "None or an integer >= 0", ClusterError)
    if opts.gpu_workers == 0 and opts.cpu_workers == 0:
        raise field_error("cluster.cpu_workers", 0, "at least one worker (gpu_workers or cpu_workers >= 1)", ClusterError)
    if not opts.cpus_per_worker > 0:
        raise field_error("cluster.cpus_per_worker", opts.cpus_per_worker, "a number > 0", ClusterError)
    if not (isinstance(opts.max_attempts, int) and opts.max_attempts >= 1):
        raise field_error("cluster.max_attempts", opts.max_attempts, "an integer >= 1", ClusterError)
    return opts


def _host_port(address: str) -> tuple[str, int] | None:
    """(host, port) of a 'HOST:PORT' or 'ray://HOST:PORT' address; None for 'local' and 'auto'."""
    if address in ("local", "auto"):
        return None
    rest = address.removeprefix("ray://")
    host, sep, port = rest.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise field_error("cluster", address, ADDRESS_FORMS, ClusterError)
    return host, int(port)


def import_ray():
    """The ``ray`` module, or a one-line error naming the extra that installs it."""
    try:
        import ray
    except ImportError:
        raise ClusterError("sweeps on a cluster need Ray: pip install 'jaxwaiter[cluster]'") from None
    return ray


def connect(opts: ClusterOptions) -> bool:
    """Connect this process to the cluster (``ray.init``); True if it started Ray here (and so
    should stop it)."""
    ray = import_ray()
    if ray.is_initialized():
        return False
    hp = _host_port(opts.address)
    if hp is not None:
        try:
            socket.create_connection(hp, timeout=opts.connect_timeout).close()
        except OSError as exc:
            raise field_error("cluster", opts.address,
                              f"no Ray head answers at {hp[0]}:{hp[1]} ({exc.strerror or exc}); start one with `ray start --head` "
                              f"and give its address ({ADDRESS_FORMS})", ClusterError) from None
    kw: dict = {"include_dashboard": False, "logging_level": "WARNING"} if opts.address == "local" else {"logging_level": "WARNING"}
    try:
        ray.init(address=None if opts.address == "local" else opts.address, **kw)
    except Exception as exc:  # Ray raises ConnectionError, RuntimeError or its own types
        msg = " ".join(str(exc).split())[:300]
        raise field_error("cluster", opts.address, f"Ray could not connect ({type(exc).__name__}: {msg}); {ADDRESS_FORMS}",
                          ClusterError) from None
    return True


class SweepWorker:
    """One worker (a Ray actor): the sweep's compiled programs on its devices, solving chunks."""

    def __init__(self, scenario, names: tuple, opts, chunk: int, batching: str | None, fail_once: str | None):

        enable_persistent_cache()
        self.fail_once = fail_once
        self.solver = ChunkSolver(scenario, names, opts, chunk, batching=batching)

    def rows(self, lo: int, values: Mapping[str, Any]) -> list[dict]:
        """The rows of the cases lo, lo + 1, ... (``ChunkSolver.rows``)."""
        if self.fail_once:
            try:
                os.close(os.open(self.fail_once, os.O_CREAT | os.O_EXCL | os.O_WRONLY))
            except FileExistsError:
                pass
            else:
                os._exit(1)
        return self.solver.rows(lo, values)

    def where(self) -> dict:
        """Process id and devices of this worker."""
        return {"pid": os.getpid(), "devices": [str(d) for d in jax.devices()]}


def _worker_counts(ray, opts: ClusterOptions, n_chunks: int) -> tuple[int, int]:
    res = ray.cluster_resources()
    n_gpu, n_cpu = int(res.get("GPU", 0)), float(res.get("CPU", 0))
    gpu = n_gpu if opts.gpu_workers is None else opts.gpu_workers
    cpu = opts.cpu_workers if opts.cpu_workers is not None else (0 if gpu else max(1, int(n_cpu // opts.cpus_per_worker)))
    gpu = min(gpu, n_chunks)
    return gpu, min(cpu, max(0, n_chunks - gpu))


def solve_on_cluster(cluster, scenario, cases: dict, solver_opts, chunk: int, todo: list, store, bar, batching=None) -> None:
    """Solve the chunks ``todo`` ([(lo, hi)]) on Ray workers, adding their rows to ``store``."""
    opts = cluster_options(cluster)
    ray = import_ray()
    started = connect(opts)
    names = tuple(cases)
    scen = jax.tree_util.tree_map(np.asarray, scenario)  # host numbers: a worker puts them on its devices
    fail_once = os.environ.get("JAXWAITER_CLUSTER_FAIL_ONCE") or None
    remote = ray.remote(SweepWorker)

    def start(kind):
        env = {"JAX_PLATFORMS": "" if kind == "gpu" else "cpu"}
        actor = remote.options(num_cpus=opts.cpus_per_worker, num_gpus=1 if kind == "gpu" else 0, max_restarts=0,
                               runtime_env={"env_vars": env}).remote(scen, names, solver_opts, chunk, batching, fail_once)
        return actor, actor.where.remote()

    starting = {}  # ready ref -> (actor, kind, since)
    idle, inflight = [], {}  # inflight: rows ref -> (actor, kind, lo, hi)
    pending = collections.deque(todo)
    attempts = collections.Counter()
    start_failures = 0
    actors = []
    try:
        n_gpu, n_cpu = _worker_counts(ray, opts, len(todo))
        kinds = ["gpu"] * n_gpu + ["cpu"] * n_cpu
        if not kinds:
            raise field_error("cluster", opts, f"at least one worker; the cluster has {ray.cluster_resources()} (give gpu_workers or "
                              "cpu_workers)", ClusterError)
        for kind in kinds:
            a, ref = start(kind)
            actors.append(a)
            starting[ref] = (a, kind, time.monotonic())
        while pending or inflight:
            while pending and idle:
                a, kind = idle.pop()
                lo, hi = pending.popleft()
                inflight[a.rows.remote(lo, {n: cases[n][lo:hi] for n in names})] = (a, kind, lo, hi)
            refs = list(inflight) + list(starting)
            done, _ = ray.wait(refs, num_returns=1, timeout=10.0)
            if not done:
                if not inflight and starting and all(time.monotonic() - t > opts.start_timeout for _, _, t in starting.values()):
                    raise ClusterError(f"no Ray worker started within {opts.start_timeout:g} s (cluster resources: "
                                       f"{ray.cluster_resources()}); the rows solved so far are in rows.jsonl, a rerun resumes")
                continue
            ref = done[0]
            if ref in starting:
                a, kind, _ = starting.pop(ref)
                try:
                    ray.get(ref)
                except ray.exceptions.RayError as exc:
                    start_failures += 1
                    if start_failures >= opts.max_attempts * max(1, len(kinds)):
                        raise ClusterError(f"Ray workers fail to start ({_cause(exc)}); is jaxwaiter installed on every node?") from None
                    a2, r2 = start(kind)
                    actors.append(a2)
                    starting[r2] = (a2, kind, time.monotonic())
                    continue
                idle.append((a, kind))
                continue
            a, kind, lo, hi = inflight.pop(ref)
            try:
                rows = ray.get(ref)
            except ray.exceptions.RayTaskError as exc:  # the solver raised: not a lost worker
                cause = getattr(exc, "cause", None)
                raise (cause if isinstance(cause, Exception) else exc) from None
            except ray.exceptions.RayError as exc:  # the worker died: the chunk goes back to the queue
                attempts[lo] += 1
                if attempts[lo] >= opts.max_attempts:
                    raise ClusterError(f"cases {lo}..{hi - 1} lost their worker {attempts[lo]} times ({_cause(exc)}); the rows "
                                       "solved so far are in rows.jsonl, a rerun resumes") from None
                print(f"jaxwaiter: warning: a Ray worker was lost solving cases {lo}..{hi - 1} ({_cause(exc)}); "
                      f"handing them out again (attempt {attempts[lo] + 1} of {opts.max_attempts})", file=sys.stderr, flush=True)
                pending.appendleft((lo, hi))
                _kill(ray, a)
                a2, r2 = start(kind)
                actors.append(a2)
                starting[r2] = (a2, kind, time.monotonic())
                continue
            store.add(rows)
            bar.advance(hi - lo)
            idle.append((a, kind))
    finally:
        for a in actors:
            _kill(ray, a)
        if started:
            ray.shutdown()


def _cause(exc: Exception) -> str:
    return " ".join(str(exc).split())[:200] or type(exc).__name__


def _kill(ray, actor) -> None:
    try:
        ray.kill(actor, no_restart=True)
    except Exception:  # already gone
        pass


__all__ = ["ClusterOptions", "SweepWorker", "cluster_options", "connect", "import_ray", "solve_on_cluster"]
