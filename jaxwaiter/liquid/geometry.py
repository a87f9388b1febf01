"""Containers and particle initialisation (host-side numpy; no tracing).

Frames: the container frame C has its origin at the centre of the inner bottom, z along the
axis (up when the cup stands upright). A conical cup of lower radius r_bottom, upper radius
r_top and height h_cup (the paper's cup 2: 23 mm, 36 mm, 88 mm) has the inner radius
r(z) = r_bottom + (r_top - r_bottom) z / h_cup. A cylinder is the cone with r_top = r_bottom.
Wall particles (Adami et al. 2012 dummy particles) sit in ``layers`` layers outside the wall.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from .._pytree import pytree_dataclass, static_field


@pytree_dataclass
class ConicalCup:
    """An upright truncated cone open at the top (the paper's Fig. 8 cup by default)."""

    r_bottom: float = static_field(default=0.023)
    """Inner radius at the bottom (m) (lower diameter 46 mm)."""
    r_top: float = static_field(default=0.036)
    """Inner radius at the rim (m) (upper diameter 72 mm)."""
    h_cup: float = static_field(default=0.088)
    """Height of the rim above the inner bottom (m)."""

    def radius(self, z):
        """Inner radius r(z) (m) at height z above the bottom."""
        return self.r_bottom + (self.r_top - self.r_bottom) * np.asarray(z) / self.h_cup

    def volume(self, h: float) -> float:
        """Liquid volume (m^3) up to the filling height h (flat surface)."""
        r0, r1 = self.r_bottom, float(self.radius(h))
        return math.pi * h * (r0 * r0 + r0 * r1 + r1 * r1) / 3.0

    def check_fill(self, h: float) -> None:
        """Raise a clear error unless 0 < h < h_cup."""
        if not (0.0 < h < self.h_cup):
            raise ValueError(f"filling height h = {h} m is invalid: 0 < h < h_cup = {self.h_cup} m")


PAPER_CUP = ConicalCup()
"""The paper's cup (Fig. 8): lower diameter 46 mm, upper 72 mm, height 88 mm."""


class Particles(NamedTuple):
    """Initial particles: fluid ``fluid`` [Pf, d], walls ``wall`` [Pw, d] (container frame),
    fluid particle mass ``mass`` (kg) and the lattice spacing ``dx`` (m)."""

    fluid: Any
    wall: Any
    mass: float
    dx: float


def _lattice(lo, hi, dx):
    axes = [np.arange(a + dx / 2, b - dx / 2 + 1e-12, dx) for a, b in zip(lo, hi)]
    mesh = np.meshgrid(*axes, indexing="ij")
    return np.stack([m.ravel() for m in mesh], axis=1)


def cup_fluid(cup: ConicalCup, h: float, dx: float, rho0: float = 1000.0) -> tuple[np.ndarray, float]:
    """Fluid particles in the cup up to height h on body-fitted rings (layers dz ~ dx, ring
    spacing dr = r(z) / round(r(z) / dx), ~2 pi r / dx points per ring), so every particle
    holds a volume ~dx^3 and the outermost ring sits dr/2 inside the wall. Returns the
    positions and the particle mass rho0 V(h) / count (the exact liquid mass)."""
    cup.check_fill(h)
    nz = max(1, round(h / dx))
    dz = h / nz
    pts = []
    for iz in range(nz):
        z = (iz + 0.5) * dz
        rz = float(cup.radius(z))
        nr = max(1, round(rz / dx))
        dr = rz / nr
        for ir in range(nr):
            rr = (ir + 0.5) * dr
            n = max(1, round(2 * math.pi * rr / dx))
            th = 2 * math.pi * (np.arange(n) + 0.5 * (iz % 2)) / n
            pts.append(np.column_stack([rr * np.cos(th), rr * np.sin(th), np.full(n, z)]))
    pts = np.concatenate(pts, axis=0)
    return pts, rho0 * cup.volume(h) / len(pts)


def cup_walls(cup: ConicalCup, dx: float, layers: int = 3, top: float | None = None) -> np.ndarray:
    """Wall particles of the cup's side (rings from z = dx/2 up to the rim, or ``top``) and
    bottom (discs below z = 0 reaching under the side layers), ``layers`` deep."""
    top = cup.h_cup if top is None else top
    slope = (cup.r_top - cup.r_bottom) / cup.h_cup
    cosa = 1.0 / math.sqrt(1.0 + slope * slope)
    rmax = cup.r_bottom + layers * dx
    disc = _lattice((-rmax, -rmax), (rmax, rmax), dx)
    disc = disc[np.hypot(disc[:, 0], disc[:, 1]) < rmax]
    pts = []
    for k in range(layers):
        off = (k + 0.5) * dx
        pts.append(np.column_stack([disc, np.full(len(disc), -off)]))
        for z in np.arange(dx / 2, top + 1e-12, dx * cosa):
            rr = float(cup.radius(z)) + off / cosa
            n = max(6, round(2 * math.pi * rr / dx))
            th = 2 * math.pi * (np.arange(n) + 0.5 * (k % 2)) / n
            pts.append(np.column_stack([rr * np.cos(th), rr * np.sin(th), np.full(n, z)]))
    return np.concatenate(pts, axis=0)


def cup_particles(cup: ConicalCup, h: float, dx: float, layers: int = 3, rho0: float = 1000.0,
                  wall_top: float | None = None) -> Particles:
    """Fluid (filled to h) and wall particles of the cup (walls up to ``wall_top``, default the rim)."""
    fluid, m = cup_fluid(cup, h, dx, rho0)
    return Particles(fluid, cup_walls(cup, dx, layers, wall_top), m, dx)


def box_particles_2d(width: float, height: float, fluid_w: float, fluid_h: float, dx: float,
                     layers: int = 3, rho0: float = 1000.0) -> Particles:
    """2-D tank [0, width] x [0, height] (walls left, right, bottom) with a fluid block
    [0, fluid_w] x [0, fluid_h] in its lower left corner (dam break, hydrostatic column)."""
    fluid = _lattice((0.0, 0.0), (fluid_w, fluid_h), dx)
    wall = _lattice((-layers * dx, -layers * dx), (width + layers * dx, height), dx)
    inside = (wall[:, 0] > 0) & (wall[:, 0] < width) & (wall[:, 1] > 0)
    return Particles(fluid, wall[~inside], rho0 * dx * dx, dx)
