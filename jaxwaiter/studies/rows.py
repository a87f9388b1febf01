"""The rows of a sweep on disk: ``sweep.json`` (what the sweep is) and ``rows.jsonl`` (one JSON
row per case), kept by the process that drives the sweep.

Rows are keyed by their case index: a row for a case that is already there is not written
again, so a chunk solved twice (a worker lost after it finished, a rerun of a chunk that was
half written) leaves one row per case. A rerun with the same sweep (same fingerprint) reads the
rows back; a line cut off by an interruption, or a repeated case, is dropped and the file is
rewritten without it before new rows are appended.
"""

from __future__ import annotations

import json
import os
from typing import Iterable

from ..errors import field_error


class RowStore:
    """The rows of one sweep by case index, mirrored to ``DIR/rows.jsonl`` when a directory is given."""

    def __init__(self, out: str | None, meta: dict):
        self.rows: dict[int, dict] = {}
        self.path = None
        if out is None:
            return
        os.makedirs(out, exist_ok=True)
        meta_path = os.path.join(out, "sweep.json")
        self.path = os.path.join(out, "rows.jsonl")
        if os.path.isfile(meta_path):
            with open(meta_path) as fh:
                old = json.load(fh)
            if old.get("fingerprint") != meta["fingerprint"]:
                raise field_error("out", out, "an empty directory or one holding this same sweep (its sweep.json describes another one)")
            self._read()
        else:
            with open(meta_path, "w") as fh:
                json.dump(meta, fh, indent=1)

    def _read(self) -> None:
        if not os.path.isfile(self.path):
            return
        with open(self.path) as fh:
            text = fh.read()
        clean = True
        for line in text.splitlines():
            if not line.strip():
                continue
            try:
                r = json.loads(line)
                i = int(r["case"])
            except (json.JSONDecodeError, KeyError, TypeError, ValueError):
                clean = False  # a row cut off by an interruption: solved again
                continue
            if i in self.rows:
                clean = False
                continue
            self.rows[i] = r
        if not clean or (text and not text.endswith("\n")):
            tmp = self.path + ".tmp"
            with open(tmp, "w") as fh:
                for i in sorted(self.rows):
                    fh.write(json.dumps(self.rows[i]) + "\n")
                fh.flush()
                os.fsync(fh.fileno())
            os.replace(tmp, self.path)

    def missing(self, lo: int, hi: int) -> bool:
        """Whether a case in [lo, hi) has no row yet."""
        return not all(i in self.rows for i in range(lo, hi))

    def add(self, rows: Iterable[dict]) -> int:
        """Keep (and append to the file, flushed) the rows of cases not seen yet; returns how many."""
        new = []
        for r in rows:
            i = int(r["case"])
            if i not in self.rows:
                self.rows[i] = r
                new.append(r)
        if new and self.path is not None:
            with open(self.path, "a") as fh:
                for r in new:
                    fh.write(json.dumps(r) + "\n")
                fh.flush()
                os.fsync(fh.fileno())
        return len(new)

    def ordered(self, n_cases: int) -> list[dict]:
        """The rows of cases 0 .. n_cases - 1 in order."""
        return [self.rows[i] for i in range(n_cases)]
