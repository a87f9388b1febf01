"""Batched studies: the Cartesian product of sweeps over simulated friction, time scaling, cup
masses and cup positions, run as one batch.

Axes (each a 1-D array of values; an absent axis keeps the scenario's value):
  mu     simulated friction coefficient of every cup (absolute)
  scale  time scaling of the trajectory (> 1 faster)
  mass   factor on every cup's mass (inertia scales alike)
  dx, dy offset of every cup's position on the tray, frame E (m)
"""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np

from ..errors import field_error
from .replay import Cases

AXES = ("mu", "scale", "mass", "dx", "dy")
"""Sweep axes, in the order of the case grid (the last varies fastest)."""


@dataclasses.dataclass(frozen=True)
class Sweep:
    """Values per axis (tuples); the batch is their Cartesian product."""

    mu: tuple | None = None
    """Simulated friction coefficients (applied to every cup)."""
    scale: tuple | None = None
    """Time-scaling factors of the trajectory (> 1: faster)."""
    mass: tuple | None = None
    """Factors on the cups' masses."""
    dx: tuple | None = None
    """Offsets of the cups along the tray's x axis (m)."""
    dy: tuple | None = None
    """Offsets of the cups along the tray's y axis (m)."""

    def axes(self) -> tuple:
        """((name, values), ...) of the axes that are swept."""
        return tuple((a, tuple(float(v) for v in getattr(self, a))) for a in AXES if getattr(self, a) is not None)


def parse_sweep(text: str) -> tuple[str, tuple]:
    """'mu=0.2:1.0:64' (start:stop:count, inclusive) or 'scale=0.9,1.0,1.1' -> (axis, values)."""
    if "=" not in text:
        raise field_error("--sweep", text, f"AXIS=START:STOP:COUNT or AXIS=V1,V2,... with AXIS one of {AXES}")
    name, spec = text.split("=", 1)
    name = name.strip()
    if name not in AXES:
        raise field_error("--sweep", text, f"an axis among {AXES}")
    try:
        if ":" in spec:
            a, b, n = spec.split(":")
            if int(n) < 1:
                raise ValueError
            values = tuple(float(v) for v in np.linspace(float(a), float(b), int(n)))
        else:
            values = tuple(float(v) for v in spec.split(","))
    except ValueError:
        raise field_error("--sweep", text, "START:STOP:COUNT (COUNT >= 1) or comma-separated numbers") from None
    return name, values


def sweep_cases(scenario, sweep: Sweep | None) -> Cases:
    """The batch of cases of a sweep (one nominal case when ``sweep`` is None)."""
    c = scenario.cups
    mu0, m0, p0 = (np.asarray(x, dtype=float) for x in (c.mu0, c.mass, c.position))
    axes = dict(sweep.axes()) if sweep is not None else {}
    for name, vals in axes.items():
        v = np.asarray(vals)
        if v.size == 0 or not np.all(np.isfinite(v)):
            raise field_error(f"sweep.{name}", vals, "a non-empty list of finite numbers")
        if name in ("mu", "scale", "mass") and np.any(v <= 0):
            raise field_error(f"sweep.{name}", vals, "positive values")
    grid = list(itertools.product(*[axes.get(a, (None,)) for a in AXES]))
    k = scenario.n_cups
    mu = np.array([np.full(k, g[0]) if g[0] is not None else mu0 for g in grid])
    scale = np.array([g[1] if g[1] is not None else 1.0 for g in grid])
    mass = np.array([m0 * (g[2] if g[2] is not None else 1.0) for g in grid])
    shift = np.array([[g[3] or 0.0, g[4] or 0.0] for g in grid])
    return Cases(mu, mass, p0[None] + shift[:, None, :], scale)
