"""Compiled programs, cached by problem structure at three levels.

1. In memory, per process: keyed by the program's name, the pytree structure and the shapes
   and dtypes of its arguments, and its static options; held in the process's one bounded
   cache of programs (``jaxwaiter._cache``, which keeps the memory mappings under the limit).
2. On disk, as serialized StableHLO (``jax.export``) in ``<cache dir>/jaxwaiter-programs/``:
   keyed by a hash of the same, the jaxwaiter version, a digest of the package's source files,
   and the jax version, backend and compiler options. A new process deserializes the program
   instead of tracing the Python code again (tracing the solver takes about 10 s).
3. JAX's persistent compilation cache (``enable_persistent_cache``): compiling the deserialized
   program there is a cache hit once any process has compiled it.

Every number is an argument (traced), so a second scenario of the same structure reuses all
three. Programs with host callbacks (``SolverOptions.verbose = 2``) skip levels 2 and 3: JAX
never stores them in its persistent cache.
"""

from __future__ import annotations

import concurrent.futures
import dataclasses
import hashlib
import os
import pickle
import threading
import time
from typing import Callable

import jax
import numpy as np

from .. import _cache, progress
from .._version import __version__
from .._xla import compiler_options, run_once_options
from .options import SolverOptions

_SOURCE_DIGEST: list[str] = []
_CACHE_EVENTS = {"hits": 0, "misses": 0}
_LISTENING: list[bool] = []
_LOCK = threading.Lock()
_PENDING: dict = {}
"""Programs ``prefetch`` is making: key -> (future of (program, seconds, note), 'loading' or
'compiling')."""
_POOL: list = []
"""The background threads that make them (created on first use)."""
POOL_THREADS = 2
"""Background threads: the iteration program and the post-processing compile side by side."""
_TRACED: set = set()
"""Program-store files this process traced and wrote (``outputs``) and has not compiled yet."""
FORMAT = 1
"""Version of the on-disk program format (part of the key)."""


def _on_event(event: str, **_kwargs) -> None:
    if event == "/jax/compilation_cache/cache_hits":
        _CACHE_EVENTS["hits"] += 1
    elif event == "/jax/compilation_cache/cache_misses":
        _CACHE_EVENTS["misses"] += 1


def _listen() -> None:
    """Count JAX's persistent-cache hits and misses (its own monitoring events)."""
    with _LOCK:
        if not _LISTENING:
            jax.monitoring.register_event_listener(_on_event)
            _LISTENING.append(True)


def source_digest() -> str:
    """SHA-256 of the package's Python sources (a changed solver never loads an old program)."""
    if not _SOURCE_DIGEST:
        root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
        h = hashlib.sha256()
        for dirpath, dirnames, filenames in os.walk(root):
            dirnames.sort()
            for fn in sorted(filenames):
                if fn.endswith(".py"):
                    path = os.path.join(dirpath, fn)
                    h.update(os.path.relpath(path, root).encode())
                    with open(path, "rb") as fh:
                        h.update(fh.read())
        _SOURCE_DIGEST.append(h.hexdigest())
    return _SOURCE_DIGEST[0]


def _avals(leaves) -> tuple:
    return tuple((tuple(np.shape(x)), str(np.result_type(x)), bool(getattr(x, "weak_type", False))) for x in leaves)


RUN_ONCE = ("init", "start", "post", "rollout-staged", "start-staged", "post-staged")
"""Programs that run once per solve, compiled with ``_xla.run_once_options`` (a warm solve takes
as long as with the default level). Another level rounds the start's last digits differently,
which moves a few hard instances from converged to capped and others back (docs/benchmarks.md)."""


def program_compiler_options(name: str) -> dict:
    """The XLA compiler options of program ``name``: ``run_once_options`` for the ``RUN_ONCE``
    programs, ``compiler_options`` for the others."""
    return run_once_options() if name in RUN_ONCE else compiler_options()


def disk_key(name: str, tree, avals: tuple, static: tuple) -> str:
    """Hex digest naming a program's file on disk (structure, shapes, options, versions)."""
    parts = (
        FORMAT, name, str(tree), avals, repr(static), __version__, source_digest(), jax.__version__,
        jax.default_backend(), bool(jax.config.jax_enable_x64), sorted(program_compiler_options(name).items()),
    )
    return hashlib.sha256(repr(parts).encode()).hexdigest()[:32]


class Program:
    """A compiled program called with the pytree arguments it was compiled for."""

    def __init__(self, exe, out_tree=None):
        self._exe, self._out_tree = exe, out_tree

    def __call__(self, *args):
        if self._out_tree is None:
            return self._exe(*args)
        return jax.tree_util.tree_unflatten(self._out_tree, self._exe(*jax.tree_util.tree_leaves(args)))


def _export(fn: Callable, static: tuple, tree, leaves):
    """(serialized StableHLO, output tree) of ``fn(*args, *static)`` on flat arguments."""
    holder = {}

    def flat(*xs):
        out = fn(*jax.tree_util.tree_unflatten(tree, xs), *static)
        out_leaves, holder["tree"] = jax.tree_util.tree_flatten(out)
        return out_leaves

    specs = [jax.ShapeDtypeStruct(np.shape(x), np.result_type(x), weak_type=bool(getattr(x, "weak_type", False))) for x in leaves]
    exp = jax.export.export(jax.jit(flat))(*specs)
    return bytes(exp.serialize()), holder["tree"]


def _read(path: str):
    try:
        with open(path, "rb") as fh:
            d = pickle.load(fh)
        return d["exported"], d["out_tree"]
    except (OSError, EOFError, KeyError, pickle.UnpicklingError, AttributeError, ImportError, TypeError):
        return None


def _write(path: str, blob: bytes, out_tree) -> None:
    os.makedirs(os.path.dirname(path), exist_ok=True)
    tmp = f"{path}.{os.getpid()}.tmp"
    with open(tmp, "wb") as fh:
        pickle.dump({"exported": blob, "out_tree": out_tree}, fh)
    os.replace(tmp, path)


def _program_key(name: str, args, static: tuple):
    """(in-memory key, flat arguments, their tree) of program ``name`` for these arguments."""
    leaves, tree = jax.tree_util.tree_flatten(args)
    return ("program", name, tree, _avals(leaves), static), leaves, tree


def compiled(name: str, fn: Callable, static: tuple, *args, cache_dir: str | None = None, label: str | None = None,
             show: bool = False, cacheable: bool = True):
    """``fn(*args, *static)`` compiled for the structure of ``args``; returns (program, seconds).

    ``cache_dir``: the persistent cache's directory (None or 'off': levels 1 only); ``label``:
    the program's name in progress output; ``show``: print the phases (``progress``);
    ``cacheable``: False for programs with host callbacks (compiled directly, never stored).
    Where ``prefetch`` started the same program in the background, waits for it instead."""
    key, leaves, tree = _program_key(name, args, static)
    with _LOCK:
        pending = _PENDING.pop(key, None)
    if pending is not None:  # made in the background (its phase is recorded there): wait for it
        future, verb = pending
        t0 = time.perf_counter()
        with progress.waiting(f"{verb} {label or name}", show=show):
            prog, seconds, note = future.result()
        progress.update(f"{verb} {label or name}: {seconds:.1f} s ({note})", show=show)
        return prog, time.perf_counter() - t0
    held = _cache.lookup(key)
    if held is not None:
        return held, 0.0
    prog, seconds, _ = _compile_now(name, fn, static, key, leaves, tree, args, cache_dir, label or name, show, cacheable)
    return prog, seconds


def prefetch(name: str, fn: Callable, static: tuple, *args, cache_dir: str | None = None, cacheable: bool = True) -> None:
    """Start compiling (or loading) the program ``compiled`` would make for these arguments in a
    background thread: XLA compiles outside Python's lock, so a program needed later (the
    post-processing) compiles while this thread compiles and runs the next one. A later
    ``compiled`` call of the same program waits for it; its phases are not shown."""
    key, leaves, tree = _program_key(name, args, static)
    with _LOCK:
        if key in _PENDING or _cache.lookup(key) is not None:
            return
        if not _POOL:
            _POOL.append(concurrent.futures.ThreadPoolExecutor(max_workers=POOL_THREADS, thread_name_prefix="jaxwaiter-compile"))
        path = _store_path(cache_dir, name, tree, leaves, static) if cacheable and cache_dir not in (None, "off") else ""
        stored = bool(path) and os.path.exists(path) and path not in _TRACED
        future = _POOL[0].submit(_compile_now, name, fn, static, key, leaves, tree, args, cache_dir, name, False, cacheable)
        _PENDING[key] = (future, "loading" if stored else "compiling")


def stored_outputs(name: str, static: tuple, *args, cache_dir: str | None = None):
    """The output structure (``jax.ShapeDtypeStruct`` leaves) of the stored program ``name`` for
    these arguments, read from the program store without compiling it; None where it is not
    stored. Lets a caller prefetch the program that takes these outputs before they exist."""
    if cache_dir in (None, "off"):
        return None
    _, leaves, tree = _program_key(name, args, static)
    path = _store_path(cache_dir, name, tree, leaves, static)
    found = _read(path) if os.path.exists(path) else None
    if found is None:
        return None
    exported = jax.export.deserialize(bytearray(found[0]))
    # placed like the outputs the program will return (committed to the default device): the
    # prefetched program then lowers, and hits the persistent cache, as the real call's does
    device = jax.sharding.SingleDeviceSharding(jax.devices()[0])
    outs = [jax.ShapeDtypeStruct(a.shape, a.dtype, weak_type=a.weak_type, sharding=device) for a in exported.out_avals]
    return jax.tree_util.tree_unflatten(found[1], outs)


def outputs(name: str, fn: Callable, static: tuple, *args, cache_dir: str | None = None, label: str | None = None,
            show: bool = False):
    """The output structure of program ``name`` for these arguments (as ``stored_outputs``),
    tracing and storing the program first where it is not stored yet (phase 'tracing <label>');
    its later compile then reads it from the store instead of tracing again. Lets a caller
    start the programs that take these outputs (``prefetch``) before this one has compiled or
    run. None without a program store."""
    if cache_dir in (None, "off"):
        return None
    key, leaves, tree = _program_key(name, args, static)
    path = _store_path(cache_dir, name, tree, leaves, static)
    with _LOCK:
        made = key in _PENDING or _cache.lookup(key) is not None
    if not made and not os.path.exists(path):
        with progress.phase(f"tracing {label or name}", kind="trace", show=show):
            try:
                blob, out_tree = _export(fn, static, tree, leaves)
            except ImportError:  # jax.export's serialization needs the flatbuffers package
                return None
            _write(path, blob, out_tree)
            _TRACED.add(path)
    return stored_outputs(name, static, *args, cache_dir=cache_dir)


def _store_path(cache_dir: str, name: str, tree, leaves, static: tuple) -> str:
    """The program store's file of a program."""
    return os.path.join(cache_dir, "jaxwaiter-programs", f"{name}-{disk_key(name, tree, _avals(leaves), static)}.jaxprog")


def _compile_now(name, fn, static, key, leaves, tree, args, cache_dir, label, show, cacheable):
    """(program, seconds, note) of ``compiled``: traced or read from the program store, then
    compiled or loaded from the persistent cache."""
    total = 0.0
    _listen()
    exportable = cacheable and cache_dir not in (None, "off")
    if exportable:
        path = _store_path(cache_dir, name, tree, leaves, static)
        found = _read(path) if os.path.exists(path) else None
        if found is None:
            with progress.phase(f"tracing {label}", kind="trace", show=show) as ph:
                try:
                    blob, out_tree = _export(fn, static, tree, leaves)
                    _write(path, blob, out_tree)
                except ImportError:  # jax.export's serialization needs the flatbuffers package
                    exportable = False
            total += ph.seconds
        else:
            blob, out_tree = found
    if not exportable:
        # traced and compiled here (the persistent cache still serves a cacheable program)
        with progress.phase(f"compiling {label}", kind="compile", show=show) as ph:
            hits0, misses0 = _CACHE_EVENTS["hits"], _CACHE_EVENTS["misses"]
            prog = _cache.build(key, lambda: Program(jax.jit(lambda *a: fn(*a, *static), compiler_options=program_compiler_options(name))
                                                     .lower(*args).compile()))
            ph.note = "from the cache" if _CACHE_EVENTS["hits"] > hits0 and _CACHE_EVENTS["misses"] == misses0 else "compiled"
        return prog, total + ph.seconds, ph.note
    traced_here = found is None or path in _TRACED
    with progress.phase(f"{'compiling' if traced_here else 'loading'} {label}", kind="compile", show=show) as ph:
        hits0, misses0 = _CACHE_EVENTS["hits"], _CACHE_EVENTS["misses"]
        exported = jax.export.deserialize(bytearray(blob))
        prog = _cache.build(key, lambda: Program(
            jax.jit(exported.call, compiler_options=program_compiler_options(name)).lower(*leaves).compile(), out_tree))
        hit = _CACHE_EVENTS["hits"] > hits0 and _CACHE_EVENTS["misses"] == misses0
        ph.note = "from the cache" if hit else "compiled"
    _TRACED.discard(path)
    total += ph.seconds
    return prog, total, ph.note

_CACHE_SET = False


def enable_persistent_cache(path: str | None = None) -> str:
    """Point JAX's persistent compilation cache at ``path`` (default: $JAXWAITER_CACHE_DIR or
    ~/.cache/jaxwaiter/jax). Returns the directory."""
    global _CACHE_SET
    path = path or os.environ.get("JAXWAITER_CACHE_DIR") or os.path.join(os.path.expanduser("~"), ".cache", "jaxwaiter", "jax")
    if path == "off":  # JAXWAITER_CACHE_DIR=off: no persistent cache
        return path
    if not _CACHE_SET:
        os.makedirs(path, exist_ok=True)
        jax.config.update("jax_compilation_cache_dir", path)
        # every compiled program is stored, however quick its compile (JAX's default keeps only
        # those over 1 s): a second process then compiles nothing, small programs included
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
        _CACHE_SET = True
    return path


LABELS = {"init": "initial guess", "start": "solver start", "steps": "solver", "post": "post-processing"}
"""Progress labels of the solver's programs."""


def program_options(opts: SolverOptions) -> SolverOptions:
    """The options the programs are compiled with: progress (verbose 1) is printed by the host
    loop, so it shares the programs of a quiet solve; verbose 2 puts host callbacks inside."""
    return dataclasses.replace(opts, verbose=0) if opts.verbose < 2 else opts


def prefetch_cached(name: str, fn, static: tuple, *args, cacheable: bool = True) -> None:
    """``prefetch`` with the persistent cache's directory (``enable_persistent_cache``)."""
    prefetch(name, fn, static, *args, cache_dir=enable_persistent_cache(), cacheable=cacheable)


def outputs_cached(name: str, fn, static: tuple, *args, show: bool = False):
    """``outputs`` in the persistent cache's directory with the solver's progress labels."""
    return outputs(name, fn, static, *args, cache_dir=enable_persistent_cache(), label=LABELS.get(name, name), show=show)


def cached(name: str, fn, static: tuple, *args, show: bool = False, cacheable: bool = True):
    """``compiled`` with the persistent cache's directory (``enable_persistent_cache``) and the
    progress label of the solver's programs; returns (program, compile seconds)."""
    return compiled(name, fn, static, *args, cache_dir=enable_persistent_cache(), label=LABELS.get(name, name),
                    show=show, cacheable=cacheable)


__all__ = ["FORMAT", "POOL_THREADS", "Program", "RUN_ONCE", "compiled", "disk_key", "outputs", "outputs_cached", "prefetch",
           "prefetch_cached", "program_compiler_options", "source_digest", "stored_outputs"]
