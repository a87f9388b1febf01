"""Progress on the terminal: named phases with a ticker of the elapsed seconds, and lines.

    from jaxwaiter import progress

    with progress.phase("compiling solver") as ph:   # "compiling solver ... 23 s", updated live
        exe = lowered.compile()
        ph.note = "from the cache"                    # the phase's final line says so
    progress.update("  iter 3  t_e 1.52 s")           # one line (clears the ticker first)

Output goes to stdout and only where it is a terminal, unless ``configure(quiet=True)``
(nothing) or the environment variable ``JAXWAITER_PROGRESS`` is ``on`` (plain lines also to a
file or pipe, no ticker) or ``off``. Every phase is recorded whether or not it is shown
(``history()``), so a command can still print one summary at the end (``summary()``).
Phases are timed on the host's wall clock (seconds).
"""

from __future__ import annotations

import dataclasses
import os
import sys
import threading
import time
from contextlib import contextmanager

TICK_SECONDS = 0.5
"""How often the live ticker rewrites its line (s)."""


@dataclasses.dataclass
class Phase:
    """One timed phase."""

    name: str
    """What ran, e.g. 'compiling solver'."""
    seconds: float = 0.0
    """Wall-clock duration (s), set when the phase ends."""
    note: str = ""
    """Set by the caller inside the phase; shown after the duration (e.g. 'from the cache')."""
    kind: str = ""
    """A tag for summaries (e.g. 'compile'); free text."""


_QUIET = False
_STREAM = None  # None: sys.stdout at the time of writing
_HISTORY: list[Phase] = []
_LOCK = threading.Lock()
_LIVE: list[str] = []  # text of the ticker line on screen ('' or one entry)


def configure(*, quiet: bool | None = None, stream=None) -> None:
    """Silence all progress output (``quiet``) or send it to ``stream`` (default stdout)."""
    global _QUIET, _STREAM
    if quiet is not None:
        _QUIET = bool(quiet)
    if stream is not None:
        _STREAM = stream


def is_quiet() -> bool:
    """Whether ``configure(quiet=True)`` is in force."""
    return _QUIET


def _out():
    return _STREAM if _STREAM is not None else sys.stdout


def _is_tty() -> bool:
    try:
        return bool(_out().isatty())
    except (AttributeError, ValueError):
        return False


def enabled() -> bool:
    """Whether progress is shown: not quiet, and stdout a terminal (or ``JAXWAITER_PROGRESS=on``)."""
    if _QUIET:
        return False
    forced = os.environ.get("JAXWAITER_PROGRESS", "").strip().lower()
    if forced in ("on", "1", "yes"):
        return True
    if forced in ("off", "0", "no"):
        return False
    return _is_tty()


def _write(text: str) -> None:
    out = _out()
    out.write(text)
    out.flush()


def _clear_live() -> None:
    if _LIVE and _LIVE[0]:
        _write("\r" + " " * len(_LIVE[0]) + "\r")
        _LIVE[0] = ""


def update(line: str, show: bool = True) -> None:
    """Print one progress line (where progress is shown and ``show``)."""
    if not (show and enabled()):
        return
    with _LOCK:
        _clear_live()
        _write(line + "\n")


@contextmanager
def phase(name: str, kind: str = "", show: bool = True):
    """Time the block as phase ``name``; on a terminal a ticker shows '<name> ... <s> s' while it
    runs, and a final line '<name>: <s> s (<note>)' follows (``show=False``: recorded only).
    Yields the ``Phase`` (set its ``note``)."""
    ph = Phase(name=name, kind=kind)
    show = show and enabled()
    try:
        with _ticking(name, show and _is_tty()) as seconds:
            try:
                yield ph
            finally:
                ph.seconds = seconds()
    finally:
        _HISTORY.append(ph)
        if show:
            with _LOCK:
                _clear_live()
                _write(f"{name}: {ph.seconds:.1f} s" + (f" ({ph.note})" if ph.note else "") + "\n")


@contextmanager
def waiting(name: str, show: bool = True):
    """The live ticker of ``phase`` alone, for waiting on work recorded elsewhere (a program
    made in the background): no final line, nothing recorded."""
    with _ticking(name, show and enabled() and _is_tty()):
        yield


@contextmanager
def _ticking(name: str, live: bool):
    """While the block runs, rewrite '<name> ... <s> s' on the terminal every ``TICK_SECONDS``
    (where ``live``); yields a function giving the seconds since the block began."""
    t0 = time.perf_counter()
    stop = threading.Event()
    ticker = None
    if live:

        def tick():
            while not stop.wait(TICK_SECONDS):
                with _LOCK:
                    text = f"{name} ... {time.perf_counter() - t0:.0f} s"
                    _clear_live()
                    _write(text)
                    _LIVE[:] = [text]

        ticker = threading.Thread(target=tick, name="jaxwaiter-progress", daemon=True)
        ticker.start()
    try:
        yield lambda: time.perf_counter() - t0
    finally:
        stop.set()
        if ticker is not None:
            ticker.join()
        if live:
            with _LOCK:
                _clear_live()


class Counter:
    """Progress through ``total`` items (sweep cases, chunks): ``advance(n)`` after each batch
    prints '<label>: done/total, rate/s, eta' (live on a terminal, one line per batch with
    ``JAXWAITER_PROGRESS=on``). ``done`` items were finished before (a resumed sweep)."""

    def __init__(self, label: str, total: int, done: int = 0, unit: str = "cases", show: bool = True):
        self.label, self.total, self.done, self.unit = label, int(total), int(done), unit
        self.show = show and enabled()
        self._t0, self._new = time.perf_counter(), 0

    def advance(self, n: int) -> None:
        """``n`` more items are finished."""
        self.done += int(n)
        self._new += int(n)
        if not self.show:
            return
        dt = time.perf_counter() - self._t0
        rate = self._new / dt if dt > 0 else 0.0
        eta = (self.total - self.done) / rate if rate > 0 else float("inf")
        text = f"{self.label}: {self.done}/{self.total} {self.unit}, {rate:.2f} {self.unit}/s, eta {eta:.0f} s"
        with _LOCK:
            _clear_live()
            if _is_tty() and self.done < self.total:
                _write(text)
                _LIVE[:] = [text]
            else:
                _write(text + "\n")


def history() -> list[Phase]:
    """Every phase that ended since the process started (or since ``reset()``)."""
    return list(_HISTORY)


def reset() -> None:
    """Forget the recorded phases."""
    _HISTORY.clear()


def summary(kind: str, label: str) -> str:
    """One line on the recorded phases of ``kind``: their count, total seconds, and how many
    ended with each note, e.g. 'programs: 4 in 1.9 s (4 from the cache)'."""
    phases = [p for p in _HISTORY if p.kind == kind]
    notes: dict[str, int] = {}
    for p in phases:
        notes[p.note or "done"] = notes.get(p.note or "done", 0) + 1
    detail = ", ".join(f"{n} {what}" for what, n in notes.items())
    return f"{label}: {len(phases)} in {sum(p.seconds for p in phases):.1f} s" + (f" ({detail})" if detail else "")


__all__ = ["Counter", "Phase", "configure", "enabled", "history", "phase", "reset", "summary", "update", "waiting"]
