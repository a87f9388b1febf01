"""Identification data as CSV: read and write.

Columns (header row, any order, extra columns ignored; the layout of ``jaxwaiter solve``'s
feedforward.csv is accepted as is):

    time              sample time (s), increasing
    q_<joint>         joint position (rad or m), every joint of the robot
    qd_<joint>        joint speed, optional: all joints or none
    qdd_<joint>       joint acceleration, optional: all joints or none (with qd_)
    tau_<joint>       measured motor torque (N m or N), every joint

Without qd_/qdd_ the derivatives are computed from q by filtering (``estimate.filtered_derivatives``).
"""

from __future__ import annotations

import csv
import os

import numpy as np

from .._pytree import pytree_dataclass, static_field
from ..errors import ScenarioError, field_error


class DataError(ScenarioError):
    """An identification data file has a missing column, a bad value or a wrong shape."""


@pytree_dataclass
class Measurements:
    """Measured joint data ([S, n] arrays, numpy); qd, qdd are None when not measured."""

    time: np.ndarray = static_field(default=None, compare=False, hash=False)
    """[S] sample times (s)."""
    q: np.ndarray = static_field(default=None, compare=False, hash=False)
    """[S, n] joint positions."""
    tau: np.ndarray = static_field(default=None, compare=False, hash=False)
    """[S, n] measured motor torques."""
    qd: np.ndarray | None = static_field(default=None, compare=False, hash=False)
    """[S, n] joint speeds, or None."""
    qdd: np.ndarray | None = static_field(default=None, compare=False, hash=False)
    """[S, n] joint accelerations, or None."""
    source: str = static_field(default="")
    """Path the data came from."""


def read_csv(path: str, joint_names: tuple) -> Measurements:
    """Read identification data for the joints ``joint_names`` (see the module docstring)."""
    if not os.path.isfile(path):
        raise field_error("data file", path, "an existing CSV file with columns time, q_<joint>, tau_<joint>", DataError)
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            reader = csv.reader(fh, strict=True)
            rows = list(reader)
    except UnicodeDecodeError as exc:
        raise DataError(f"data file {path}: not a UTF-8 text (CSV) file: {exc}") from None
    except csv.Error as exc:
        raise DataError(f"data file {path}: line {reader.line_num}: not valid CSV: {exc}") from None
    if not rows:
        raise field_error("data file", path, "a CSV file with a header row", DataError)
    header = [h.strip() for h in rows[0]]
    body = [r for r in rows[1:] if r and any(x.strip() for x in r)]
    col = {h: i for i, h in enumerate(header)}
    expected = ["time"] + [f"q_{j}" for j in joint_names] + [f"tau_{j}" for j in joint_names]
    missing = [c for c in expected if c not in col]
    if missing:
        raise field_error(
            f"columns of {path!r}", missing[0] if len(missing) == 1 else missing,
            f"present: the file needs {expected} (optionally qd_<joint>, qdd_<joint> for all joints); it has {header}", DataError,
        )
    opt = {k: [f"{k}_{j}" for j in joint_names] for k in ("qd", "qdd")}
    have = {k: [c in col for c in cols] for k, cols in opt.items()}
    for k, flags in have.items():
        if any(flags) and not all(flags):
            absent = [c for c, f in zip(opt[k], flags) if not f]
            raise field_error(f"columns of {path!r}", absent, f"present for every joint or none: {opt[k]}", DataError)
    if have["qd"][0] != have["qdd"][0]:
        raise field_error(f"columns of {path!r}", "qd_ without qdd_ (or qdd_ without qd_)", "both qd_<joint> and qdd_<joint>, or neither", DataError)
    if len(body) < 2:
        raise field_error(f"rows of {path!r}", len(body), "at least 2 data rows", DataError)
    arr = np.full((len(body), len(header)), np.nan)
    for i, r in enumerate(body):
        if len(r) != len(header):
            raise field_error(f"row {i + 2} of {path!r}", f"{len(r)} fields", f"{len(header)} fields, one per header column", DataError)
        for k in range(len(header)):
            try:
                arr[i, k] = float(r[k])
            except ValueError:
                raise field_error(f"{header[k]} in row {i + 2} of {path!r}", r[k], "a number", DataError) from None

    def take(cols):
        x = arr[:, [col[c] for c in cols]]
        bad = np.argwhere(~np.isfinite(x))
        if bad.size:
            i, k = bad[0]
            raise field_error(f"{cols[k]} in row {i + 2} of {path!r}", float(x[i, k]), "a finite number", DataError)
        return x

    t = take(["time"])[:, 0]
    if np.any(np.diff(t) <= 0):
        i = int(np.argmax(np.diff(t) <= 0)) + 1
        raise field_error(f"time in row {i + 2} of {path!r}", float(t[i]), f"increasing times (previous row: {t[i - 1]!r})", DataError)
    meas = {"time": t, "q": take([f"q_{j}" for j in joint_names]), "tau": take([f"tau_{j}" for j in joint_names])}
    if have["qd"][0]:
        meas.update(qd=take(opt["qd"]), qdd=take(opt["qdd"]))
    return Measurements(source=os.path.abspath(path), **meas)


def write_csv(path: str, joint_names, time, q, tau, qd=None, qdd=None) -> str:
    """Write identification data (feedforward.csv's layout; qd_, qdd_ columns when given)."""
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    cols = [np.asarray(time)[:, None], np.asarray(q)]
    head = ["time"] + [f"q_{n}" for n in joint_names]
    if qd is not None:
        cols += [np.asarray(qd), np.asarray(qdd)]
        head += [f"qd_{n}" for n in joint_names] + [f"qdd_{n}" for n in joint_names]
    cols.append(np.asarray(tau))
    head += [f"tau_{n}" for n in joint_names]
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(head)
        for row in np.concatenate(cols, axis=1):
            w.writerow([f"{x:.12g}" for x in row])
    return path
