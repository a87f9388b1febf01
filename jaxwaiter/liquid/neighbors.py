"""Fixed-size neighbour search on a uniform grid, suited to jit and vmap.

The box [lower, upper] is cut into cubic cells of edge >= the search radius; particles are
sorted by cell, and every particle looks at the 3^d cells around its own, at most
``max_per_cell`` particles each. The candidates within the radius are compacted into a fixed
``[P, max_neighbors]`` list (padded with the sentinel index P). Particles outside the box are
clipped into its edge cells (their distances stay exact); inactive particles go into a dummy
cell that no one visits. Overflow of either fixed size is reported, never silent.

``cell_table`` sorts one set of particles by cell; ``search`` finds, for any query points,
their neighbours in such a table (the SPH asks twice: fluid particles among all particles,
and wall particles among the fluid); ``neighbor_list`` is the all-pairs case.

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
    max_wall_neighbors: int = static_field(default=64)
    """Length of a wall particle's list of fluid neighbours (overflow is reported)."""
    max_wet_walls: int = static_field(default=0)
    """Wall particles with fluid neighbours kept per build (0: all walls; overflow is reported)."""

    @property
    def n_cells(self) -> int:
        """Number of cells."""
        return int(np.prod(self.shape))


def make_grid(lower, upper, radius: float, max_per_cell: int = 32, max_neighbors: int = 96,
              max_wall_neighbors: int = 64, max_wet_walls: int = 0) -> Grid:
    """A grid of cells of edge ``radius`` covering the box [lower, upper]."""
    lower = tuple(float(v) for v in lower)
    upper = tuple(float(v) for v in upper)
    if radius <= 0:
        raise ValueError(f"neighbour search radius = {radius} is invalid: > 0")
    shape = tuple(max(1, int(np.ceil((u - lo) / radius))) for lo, u in zip(lower, upper))
    return Grid(lower, float(radius), shape, int(max_per_cell), int(max_neighbors), int(max_wall_neighbors),
                int(max_wet_walls))


class NeighborList(NamedTuple):
    """``index`` [P, K] neighbours (sentinel P = none) and ``overflow`` [] bool."""

    index: Any
    overflow: Any


class CellTable(NamedTuple):
    """Particles sorted by cell: ``order`` [n] particle indices in cell order, ``start`` and
    ``counts`` [n_cells + 1] (the last cell holds the particles left out)."""

    order: Any
    start: Any
    counts: Any


def _cell_coords(grid: Grid, x):
    lo = jnp.asarray(grid.lower, dtype=x.dtype)[None, :]
    c = jnp.floor((x - lo) / grid.cell).astype(jnp.int32)
    return jnp.clip(c, 0, jnp.asarray(grid.shape, jnp.int32)[None, :] - 1)


def _flat(grid: Grid, c):
    strides = np.cumprod((1,) + grid.shape[:-1]).astype(np.int32)
    return jnp.sum(c * jnp.asarray(strides)[None, :], axis=-1)


def cell_table(grid: Grid, x, member) -> CellTable:
    """Sort the particles x [n, d] with ``member`` [n] True by cell (the others are left out)."""
    n = x.shape[0]
    ncell = grid.n_cells
    cid = jnp.where(member, _flat(grid, _cell_coords(grid, x)), ncell)
    order = jnp.argsort(cid).astype(jnp.int32)
    counts = jax.ops.segment_sum(jnp.ones(n, jnp.int32), cid, num_segments=ncell + 1)
    return CellTable(order, jnp.cumsum(counts) - counts, counts)


def search(grid: Grid, table: CellTable, x, q, q_on, radius, max_neighbors: int, self_index=None):
    """Neighbours of the query points q [Q, d] (rows with ``q_on`` [Q] False stay empty)
    among the particles x [n, d] of ``table`` within ``radius``, excluding the particle
    ``self_index`` [Q] of each row; returns (list [Q, max_neighbors] int32 with sentinel n,
    overflow [] bool: a list or a cell was too short, peak [2] int32: the longest list and
    the fullest cell this search needed; the list length is exact when no cell overflowed,
    a lower bound otherwise)."""
    n, d = x.shape
    kc, kn = grid.max_per_cell, int(max_neighbors)
    ncell = grid.n_cells
    offs = jnp.asarray(list(itertools.product((-1, 0, 1), repeat=d)), jnp.int32)  # [3^d, d]
    shape = jnp.asarray(grid.shape, jnp.int32)
    own = jnp.full(q.shape[0], -1, jnp.int32) if self_index is None else jnp.asarray(self_index, jnp.int32)

    def one(ci, xi, ai, si):
        nc = ci[None, :] + offs
        inside = jnp.all((nc >= 0) & (nc < shape[None, :]), axis=1)
        ncid = jnp.where(inside, _flat(grid, jnp.clip(nc, 0, shape[None, :] - 1)), ncell)
        slot = jnp.arange(kc, dtype=jnp.int32)[None, :]
        valid = inside[:, None] & (slot < table.counts[ncid][:, None])
        j = table.order[jnp.clip(table.start[ncid][:, None] + slot, 0, n - 1)].reshape(-1)
        valid = valid.reshape(-1)
        r2 = jnp.sum(jnp.square(x[j] - xi[None, :]), axis=1)
        ok = valid & (j != si) & (r2 < radius * radius) & ai
        pos = jnp.cumsum(ok.astype(jnp.int32)) - 1
        out = jnp.full(kn, n, jnp.int32).at[jnp.where(ok, pos, kn)].set(j, mode="drop")
        return out, jnp.sum(ok).astype(jnp.int32)

    idx, count = jax.vmap(one)(_cell_coords(grid, q), q, q_on, own)
    peak = jnp.stack([jnp.max(count, initial=0), jnp.max(table.counts[:ncell], initial=0)]).astype(jnp.int32)
    return idx, (peak[0] > kn) | (peak[1] > kc), peak


def neighbor_list(grid: Grid, x, active, radius) -> NeighborList:
    """Neighbours j != i of every particle i with |x_i - x_j| < radius (active ones only)."""
    p = x.shape[0]
    idx, over, _peak = search(grid, cell_table(grid, x, active), x, x, active, radius, grid.max_neighbors,
                              jnp.arange(p, dtype=jnp.int32))
    return NeighborList(idx, over)
