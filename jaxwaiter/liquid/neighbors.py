"""Fixed-size neighbour search on a uniform grid, suited to jit and vmap.

The box [lower, upper] is cut into cubic cells of edge >= the search radius; particles are
sorted by cell, and every particle looks at the 3^d cells around its own, at most
``max_per_cell`` particles each. The candidates within the radius are compacted into a fixed
``[P, max_neighbors]`` list (padded with the sentinel index P). Particles outside the box are
clipped into its edge cells (their distances stay exact); inactive particles go into a dummy
cell that no one visits. Overflow of either fixed size is reported, never silent.

Shapes: x [P, d], active [P] bool, list [P, K] int32 (K = max_neighbors).
"""

from __future__ import annotations

import itertools
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .._pytree import pytree_dataclass, static_field


@pytree_dataclass
class Grid:
    """A uniform cell grid over a box (static: shapes depend on it)."""

    lower: tuple = static_field(default=(0.0, 0.0, 0.0))
    """Lower corner of the box (m), d values."""
    cell: float = static_field(default=0.01)
    """Cell edge (m), at least the search radius."""
    shape: tuple = static_field(default=(1, 1, 1))
    """Cells per axis, d values."""
    max_per_cell: int = static_field(default=32)
    """Particles looked at per cell (overflow is reported)."""
    max_neighbors: int = static_field(default=96)
    """Length of each particle's neighbour list (overflow is reported)."""

    @property
    def n_cells(self) -> int:
        """Number of cells."""
        return int(np.prod(self.shape))


def make_grid(lower, upper, radius: float, max_per_cell: int = 32, max_neighbors: int = 96) -> Grid:
    """A grid of cells of edge ``radius`` covering the box [lower, upper]."""
    lower = tuple(float(v) for v in lower)
    upper = tuple(float(v) for v in upper)
    if radius <= 0:
        raise ValueError(f"neighbour search radius = {radius} is invalid: > 0")
    shape = tuple(max(1, int(np.ceil((u - lo) / radius))) for lo, u in zip(lower, upper))
    return Grid(lower, float(radius), shape, int(max_per_cell), int(max_neighbors))


class NeighborList(NamedTuple):
    """``index`` [P, K] neighbours (sentinel P = none) and ``overflow`` [] bool."""

    index: Any
    overflow: Any


def _cell_coords(grid: Grid, x):
    lo = jnp.asarray(grid.lower, dtype=x.dtype)[None, :]
    c = jnp.floor((x - lo) / grid.cell).astype(jnp.int32)
    return jnp.clip(c, 0, jnp.asarray(grid.shape, jnp.int32)[None, :] - 1)


def _flat(grid: Grid, c):
    strides = np.cumprod((1,) + grid.shape[:-1]).astype(np.int32)
    return jnp.sum(c * jnp.asarray(strides)[None, :], axis=-1)


def neighbor_list(grid: Grid, x, active, radius) -> NeighborList:
    """Neighbours j != i of every particle i with |x_i - x_j| < radius (active ones only)."""
    p, d = x.shape
    kc, kn = grid.max_per_cell, grid.max_neighbors
    ncell = grid.n_cells
    coords = _cell_coords(grid, x)
    cid = jnp.where(active, _flat(grid, coords), ncell)
    order = jnp.argsort(cid)
    counts = jax.ops.segment_sum(jnp.ones(p, jnp.int32), cid, num_segments=ncell + 1)
    start = jnp.cumsum(counts) - counts
    offs = jnp.asarray(list(itertools.product((-1, 0, 1), repeat=d)), jnp.int32)  # [3^d, d]
    shape = jnp.asarray(grid.shape, jnp.int32)

    def one(i, ci, xi, ai):
        nc = ci[None, :] + offs
        inside = jnp.all((nc >= 0) & (nc < shape[None, :]), axis=1)
        ncid = jnp.where(inside, _flat(grid, jnp.clip(nc, 0, shape[None, :] - 1)), ncell)
        slot = jnp.arange(kc, dtype=jnp.int32)[None, :]
        valid = inside[:, None] & (slot < counts[ncid][:, None])
        j = order[jnp.clip(start[ncid][:, None] + slot, 0, p - 1)].reshape(-1)
        valid = valid.reshape(-1)
        r2 = jnp.sum(jnp.square(x[j] - xi[None, :]), axis=1)
        ok = valid & (j != i) & (r2 < radius * radius) & ai
        pos = jnp.cumsum(ok.astype(jnp.int32)) - 1
        out = jnp.full(kn, p, jnp.int32).at[jnp.where(ok, pos, kn)].set(j.astype(jnp.int32), mode="drop")
        return out, jnp.sum(ok) > kn

    idx, over = jax.vmap(one)(jnp.arange(p, dtype=jnp.int32), coords, x, active)
    overflow = jnp.any(over) | jnp.any(counts[:ncell] > kc)
    return NeighborList(idx, overflow)
