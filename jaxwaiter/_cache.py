"""One bounded, least-recently-used cache of the process's compiled programs.

XLA's CPU backend maps every compiled kernel into memory separately: one solver program adds
6,000 (one joint) to 22,000 (six joints, reverse-mode gradient) memory mappings, and Linux
refuses more than ``vm.max_map_count`` (65,530 by default) per process; XLA then aborts the
process inside the next compile ("LLVM compilation error: Cannot allocate memory"). So the
programs that ``solve``, ``sweep``, ``optimal_time_gradient`` and ``design_layout`` compile
are held here, ahead-of-time compiled and keyed by problem structure, with the mappings each
one added (lines of ``/proc/self/maps`` before and after its compile). Before a compile the
cache drops its least recently used programs until the process's mappings plus the largest
program seen so far fit under the budget; a dropped executable is freed (its mappings go
away), and the persistent compilation cache (``solver.programs.enable_persistent_cache``) makes
loading it again cheap.

The budget is ``MAP_FRACTION`` of the limit, read from ``$JAXWAITER_MAP_LIMIT`` or else
``/proc/sys/vm/max_map_count`` (65,530 where neither can be read). Off Linux (no
``/proc/self/maps``) nothing is counted and nothing is dropped.
"""

from __future__ import annotations

import collections
import gc
import os
import threading
import time
from typing import Any, Callable

import jax
import numpy as np

DEFAULT_MAP_LIMIT = 65530
"""Linux's default vm.max_map_count (mappings per process)."""

MAP_FRACTION = 0.75
"""Share of the mapping limit the cached programs and the next compile may reach together."""

FIRST_PROGRAM_MAPS = 25000
"""Mappings assumed for the next compile before any program was measured (a six-joint gradient
program adds about 22,000)."""


def map_count(path: str = "/proc/self/maps") -> int | None:
    """Number of memory mappings of this process (None where /proc is not available)."""
    try:
        with open(path, "rb") as fh:
            return sum(1 for _ in fh)
    except OSError:
        return None


def map_limit() -> int:
    """The mapping limit the cache keeps under: $JAXWAITER_MAP_LIMIT, else vm.max_map_count."""
    env = os.environ.get("JAXWAITER_MAP_LIMIT")
    if env:
        try:
            value = int(env)
        except ValueError:
            value = 0
        if value <= 0:
            from .errors import field_error

            raise field_error("JAXWAITER_MAP_LIMIT", env, "a positive integer (memory mappings per process)")
        return value
    try:
        with open("/proc/sys/vm/max_map_count") as fh:
            return int(fh.read().strip())
    except (OSError, ValueError):
        return DEFAULT_MAP_LIMIT


class _Entry:
    __slots__ = ("value", "maps")

    def __init__(self, value, maps: int):
        self.value, self.maps = value, maps


_PROGRAMS: collections.OrderedDict[Any, _Entry] = collections.OrderedDict()
_LOCK = threading.RLock()
_STATS = {"compiles": 0, "dropped": 0, "largest": 0}


def _leaf_type(x) -> tuple:
    return (np.shape(x), np.result_type(x))


def program_key(name: str, static: tuple, args: tuple) -> tuple:
    """Cache key of program ``name``: the pytree structure, shapes and dtypes of ``args`` and
    the static values (options); numbers are not part of it."""
    leaves, tree = jax.tree_util.tree_flatten(args)
    return (name, tree, tuple(_leaf_type(x) for x in leaves), static)


def make_room(expected: int | None = None) -> None:
    """Drop least recently used programs until this process's mappings plus ``expected`` more
    (default: the largest program measured so far) fit under the budget."""
    now = map_count()
    if now is None or not _PROGRAMS:
        return
    need = expected if expected is not None else (_STATS["largest"] or FIRST_PROGRAM_MAPS)
    budget = int(MAP_FRACTION * map_limit())
    if now + need <= budget:
        return
    while _PROGRAMS and now + need > budget:
        freed = 0
        while _PROGRAMS and now - freed + need > budget:
            _, entry = _PROGRAMS.popitem(last=False)
            freed += max(entry.maps, 0)
            _STATS["dropped"] += 1
        release()
        after = map_count()
        if after is None or after >= now:  # nothing came back: stop dropping
            break
        now = after


def release() -> None:
    """Free what dropped programs held: JAX's own caches and unreferenced executables."""
    jax.clear_caches()
    gc.collect()


def lookup(key) -> Any | None:
    """The program held under ``key`` (marked as used last), or None."""
    with _LOCK:
        entry = _PROGRAMS.get(key)
        if entry is None:
            return None
        _PROGRAMS.move_to_end(key)
        return entry.value


def build(key, make: Callable[[], Any]) -> Any:
    """Make room, then ``make()`` the program (compile or load it), hold it under ``key`` with
    the mappings its making added, and return it. Safe from two threads (a program compiled in
    the background): the cache's own steps hold a lock, the compile does not (its mappings
    then count those of a compile running beside it too)."""
    with _LOCK:
        make_room()
    before = map_count()
    value = make()
    after = map_count()
    maps = (after - before) if before is not None and after is not None else 0
    with _LOCK:
        _PROGRAMS[key] = _Entry(value, maps)
        _STATS["compiles"] += 1
        _STATS["largest"] = max(_STATS["largest"], maps)
    return value


def compiled(name: str, fn: Callable, static: tuple, *args) -> tuple[Any, float]:
    """``fn(*args, *static)`` compiled ahead of time for the structure of ``args``, from the
    cache or compiled now (making room first). Returns (executable, compile seconds; 0 when
    cached)."""
    from ._xla import jit as xla_jit

    key = program_key(name, static, args)
    exe = lookup(key)
    if exe is not None:
        return exe, 0.0
    t0 = time.perf_counter()
    exe = build(key, lambda: xla_jit(lambda *a: fn(*a, *static)).lower(*args).compile())
    return exe, time.perf_counter() - t0


def call(name: str, fn: Callable, static: tuple, *args):
    """``fn(*args, *static)`` through the cached compiled program (``compiled``)."""
    exe, _ = compiled(name, fn, static, *args)
    return exe(*args)


def clear() -> None:
    """Drop every cached program and free it."""
    _PROGRAMS.clear()
    release()


def info() -> dict:
    """Programs held, their mappings, compiles and drops so far, the budget and the current count."""
    return dict(
        programs=len(_PROGRAMS), program_maps=sum(e.maps for e in _PROGRAMS.values()), compiles=_STATS["compiles"],
        dropped=_STATS["dropped"], largest=_STATS["largest"], budget=int(MAP_FRACTION * map_limit()), maps=map_count(),
    )


__all__ = ["build", "call", "clear", "compiled", "lookup", "info", "make_room", "map_count", "map_limit", "program_key", "release"]
