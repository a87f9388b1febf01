"""Weakly-compressible SPH of water in a moving container (paper Section 6).

Method (one concept each, all standard):
- Wendland C2 kernel (``kernels``), smoothing length h = 1.3 dx, support 2h.
- Continuity equation for the density with the delta-SPH diffusion term of Molteni &
  Colagrossi (2009) (delta = 0.1) applied to the density minus its hydrostatic part
  (Fourtakas et al. 2019); Tait equation of state p = B ((rho/rho0)^7 - 1),
  B = rho0 c0^2 / 7, with an artificial speed of sound c0 >= 10 u_max (density error ~1 %).
- Momentum: symmetric pressure gradient, Monaghan artificial viscosity (alpha = 0.02, needed
  for stability at these resolutions; it dominates the physical viscosity) plus the laminar
  viscosity of Morris et al. (1997) with the real nu = 1e-6 m^2/s, between fluid particles.
- Walls: the generalised wall boundary of Adami, Hu & Adams (2012): dummy particles, at rest in
  the container frame, whose pressure is extrapolated from the fluid including the body force;
  free slip (no viscous wall term).
- Non-inertial container frame C: per unit mass b - alpha x r - 2 omega x v - omega x (omega x r)
  with b = R^T (g - a_O) (``motion``); walls need no motion.
- Symplectic (semi-implicit) Euler time stepping with a fixed step dt = 0.2 h / c0. Neighbour
  lists of radius 2h + skin (``neighbors``) are rebuilt whenever a fluid particle has moved
  more than half the skin since the last build, so no pair within 2h is missed. Two lists:
  each fluid particle's neighbours among all particles (momentum, continuity) and each wall
  particle's fluid neighbours (wall pressure); walls never need forces of their own.
- Spill: a fluid particle leaves the cup when it is outside the inner wall radius at or above
  the rim (z >= h_cup); its time, world position and world velocity are recorded, it is
  removed from the simulation, and its landing point follows from a ballistic flight to the
  ground plane z_world = ``ground`` (``landing_points``).
- Lost: a fluid particle that leaves the neighbour grid's box by any other way (through a
  wall, or up out of the box) is removed too and its time recorded (``lost_time``); it is no
  spill. Kept, it would fall forever: its speed would force a list build every step or two,
  and clipped into the box's edge cells it would fill them until they overflow.

float32: the SPH runs in float32 on purpose (GPU throughput; memory). Positions live in a
0.1 m box, so float32 resolves 1e-8 m, far below dx ~ 1e-3 m; the method's own errors (weak
compressibility ~1 %, kernel discretisation) dominate its rounding by orders of magnitude.
Pass dtype=jnp.float64 to ``make_system`` for a float64 run.

Shapes: P = Pf + Pw particles (fluid first, then walls), d = 2 or 3 dimensions; state x, v
[P, d], rho [P]; records per block [B, ...] with B = n_steps / record_every. Inside the time
loop only the Pf fluid slots are carried (walls are at rest).
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .._pytree import pytree_dataclass, static_field
from .geometry import ConicalCup, Particles
from .kernels import wendland_grad_factor, wendland_w
from .motion import ContainerMotion, body_force, sample
from .neighbors import Grid, cell_table, make_grid, search


@pytree_dataclass
class SPHParams:
    """Physical and numerical parameters (numbers are traced; shapes are static)."""

    dx: Any = 0.003
    """Initial particle spacing (m)."""
    rho0: Any = 1000.0
    """Rest density of water (kg/m^3)."""
    nu: Any = 1e-6
    """Kinematic viscosity of water (m^2/s)."""
    c0: Any = 10.0
    """Artificial speed of sound (m/s), >= 10 times the largest flow speed."""
    alpha: Any = 0.02
    """Monaghan artificial viscosity coefficient (-)."""
    delta: Any = 0.1
    """delta-SPH density diffusion coefficient (-)."""
    h_factor: float = static_field(default=1.3)
    """Smoothing length h = h_factor dx."""
    skin: float = static_field(default=0.15)
    """Neighbour-list skin as a fraction of the support 2h."""
    cfl: float = static_field(default=0.2)
    """dt = cfl h / c0 (0.25 let a still 2-D column go unstable after 0.25 s; 0.2 is stable)."""

    @property
    def h(self):
        """Smoothing length (m)."""
        return self.h_factor * self.dx

    @property
    def dt(self):
        """Time step (s)."""
        return self.cfl * self.h / self.c0


@pytree_dataclass
class System:
    """Particles and container of one simulation (arrays [P] / [P, d])."""

    x0: Any
    """[P, d] initial positions, container frame C (m)."""
    rho_init: Any
    """[P] initial densities (hydrostatic) (kg/m^3)."""
    mass: Any
    """[P] particle masses (kg)."""
    is_fluid: Any
    """[P] True for fluid, False for wall particles."""
    fluid_on: Any
    """[P] True for fluid particles present at the start (False: padding, for vmap over fills)."""
    r_bottom: Any
    """[] inner radius at the bottom (m) (spill test; inf: no spill test)."""
    r_top: Any
    """[] inner radius at the rim (m)."""
    h_cup: Any
    """[] rim height (m) (inf: no spill test)."""
    grid: Grid = static_field(default=None)
    """Neighbour grid (static)."""
    n_fluid: int = static_field(default=0)
    """Number of fluid slots Pf (fluid particles and padding come first, walls after)."""


class SPHState(NamedTuple):
    """Evolving state: positions ``x`` [P, d], velocities ``v`` [P, d] (container frame),
    densities ``rho`` [P], ``active`` [P] (fluid still in the cup, and walls), spill records
    ``spill_time`` [P] (inf if not spilled), ``spill_pos`` / ``spill_vel`` [P, d] (world),
    ``lost_time`` [P] (when the particle left the grid's box other than over the rim; inf if not)."""

    x: Any
    v: Any
    rho: Any
    active: Any
    spill_time: Any
    spill_pos: Any
    spill_vel: Any
    lost_time: Any


class Records(NamedTuple):
    """Per block of steps: time ``t`` [B], fluid centre of mass ``com`` [B, d] (C frame),
    highest fluid particle ``z_max`` [B] (m, C frame), its height at the wall ``z_wall`` [B]
    (highest fluid particle within 1.5 dx of the wall), particles spilled so far
    ``n_spilled`` [B], largest speed ``v_max`` [B] (m/s), neighbour overflow ``overflow`` [B]
    (a list used in the block was too short: results not to be used; per member of a stack),
    largest first coordinate of a fluid particle ``x_front`` [B] (m, e.g. a dam-break front),
    the neighbour-list builds in the block ``rebuilds`` [B], the particles lost so far
    ``n_lost`` [B] (left the grid's box other than over the rim), and ``peak`` [B, 4] the
    largest sizes the block's builds needed: fluid list, wall list, grid cell, wet walls
    (compare with ``Grid.max_neighbors``, ``max_wall_neighbors``, ``max_per_cell``,
    ``max_wet_walls``)."""

    t: Any
    com: Any
    z_max: Any
    z_wall: Any
    n_spilled: Any
    v_max: Any
    overflow: Any
    x_front: Any
    rebuilds: Any
    n_lost: Any
    peak: Any


class SPHResult(NamedTuple):
    """Final ``state``, the ``records``, the time step ``dt``, ``skin_ok`` (at every force
    evaluation no fluid particle had moved more than half the skin since its list was built,
    so no neighbour within the support was missed; a run with ``skin_ok`` False, or with any
    ``records.overflow``, must not be reported) and ``n_rebuilds`` (neighbour-list builds,
    the first one included)."""

    state: SPHState
    records: Records
    dt: Any
    skin_ok: Any
    n_rebuilds: Any


def tait_pressure(rho, rho0, c0):
    """Tait equation of state, gamma = 7."""
    b = rho0 * c0 * c0 / 7.0
    return b * ((rho / rho0) ** 7 - 1.0)


def tait_density(p, rho0, c0):
    """Inverse of ``tait_pressure``."""
    b = rho0 * c0 * c0 / 7.0
    return rho0 * jnp.maximum(p / b + 1.0, 1e-6) ** (1.0 / 7.0)


def make_system(particles: Particles, params: SPHParams, *, lower, upper, gravity: float = 9.81,
                fill_height: float | None = None, cup: ConicalCup | None = None, n_fluid_max: int | None = None,
                max_per_cell: int | None = None, max_neighbors: int | None = None,
                max_wall_neighbors: int | None = None, max_wet_walls: int | None = None,
                capacity: float = 1.0, dtype=jnp.float32) -> System:
    """Assemble a ``System`` from host particles. The fluid starts at hydrostatic density for
    a free surface at ``fill_height`` (default: the top fluid particle + dx/2). ``n_fluid_max``
    pads the fluid block with inactive particles so that systems of different fillings stack
    (``stack_systems``) for vmap. ``lower``/``upper``: the neighbour grid's box (C frame).
    ``max_wet_walls``: compute the wall pressure only for this many wall particles, those with
    fluid within 2h + skin at each build (default: all walls; more wet walls than this is
    reported as overflow). List and cell sizes: by default a list holds 1.35 times, a cell
    1.8 times the initial lattice's particles in the sphere of radius 2h + skin / in a cell
    (the largest local compression and wall-corner crowding they allow); ``capacity``
    multiplies both (a run that overflowed is run again with a larger one)."""
    if not capacity > 0.0:
        raise ValueError(f"capacity = {capacity} is invalid: > 0 (a factor on the default list and cell sizes)")
    fluid, wall = np.asarray(particles.fluid, float), np.asarray(particles.wall, float)
    d = fluid.shape[1]
    nf = len(fluid)
    nmax = nf if n_fluid_max is None else int(n_fluid_max)
    if nmax < nf:
        raise ValueError(f"n_fluid_max = {nmax} is invalid: at least the {nf} fluid particles of this filling")
    top = fluid[:, -1].max() + particles.dx / 2 if fill_height is None else fill_height
    rho0, c0 = float(params.rho0), float(params.c0)
    p_h = rho0 * gravity * np.maximum(top - fluid[:, -1], 0.0)
    rho_f = rho0 * (p_h / (rho0 * c0 * c0 / 7.0) + 1.0) ** (1.0 / 7.0)
    pad = nmax - nf
    park = np.asarray(upper, float)[None, :] + 10.0 * particles.dx
    x0 = np.concatenate([fluid, np.repeat(park, pad, axis=0), wall])
    rho = np.concatenate([rho_f, np.full(pad, rho0), np.full(len(wall), rho0)])
    mass = np.concatenate([np.full(nmax, particles.mass), np.full(len(wall), rho0 * particles.dx**d)])
    is_fluid = np.concatenate([np.ones(nmax, bool), np.zeros(len(wall), bool)])
    on = np.concatenate([np.ones(nf, bool), np.zeros(pad, bool), np.zeros(len(wall), bool)])
    h = params.h_factor * particles.dx
    radius = 2.0 * h * (1.0 + params.skin)
    dens = (radius / particles.dx) ** d
    kc = max_per_cell or math.ceil(1.8 * capacity * dens) + 4
    kn = max_neighbors or math.ceil((math.pi if d == 2 else 4.0 * math.pi / 3.0) * dens * 1.35 * capacity) + 4
    # a wall particle sees fluid on one side only: at most about half the sphere
    kw = max_wall_neighbors or math.ceil(0.6 * kn)
    grid = make_grid(lower, upper, radius, kc, kn, kw, max_wet_walls or 0)
    f = lambda a: jnp.asarray(a, dtype)
    inf = float("inf")
    return System(
        f(x0), f(rho), f(mass), jnp.asarray(is_fluid), jnp.asarray(on),
        f(cup.r_bottom if cup else inf), f(cup.r_top if cup else inf), f(cup.h_cup if cup else inf), grid, nmax,
    )


def stack_systems(systems: list[System]) -> System:
    """Stack systems of equal particle counts and grid (e.g. fillings padded to one
    ``n_fluid_max``) along a leading axis for vmap."""
    grids = {s.grid for s in systems}
    if len(grids) != 1:
        raise ValueError("stack_systems: the systems' grids differ; build them with the same box and parameters")
    return jax.tree_util.tree_map(lambda *a: jnp.stack(a), *systems)


def initial_state(sys: System) -> SPHState:
    """Fluid at rest at its initial (hydrostatic) density."""
    p, _d = sys.x0.shape
    inf = jnp.full(p, jnp.inf, sys.x0.dtype)
    active = sys.fluid_on | ~sys.is_fluid
    z = jnp.zeros_like(sys.x0)
    return SPHState(sys.x0, z, sys.rho_init, active, inf, z, z, inf)


def _fictitious(fs, x, v, dim: int):
    """[n, d] -alpha x r - 2 omega x v - omega x (omega x r) (zero in 2-D)."""
    if dim == 2:
        return jnp.zeros_like(x)
    om = jnp.broadcast_to(fs.omega[None, :], x.shape)
    al = jnp.broadcast_to(fs.alpha[None, :], x.shape)
    return -jnp.cross(al, x) - 2.0 * jnp.cross(om, v) - jnp.cross(om, jnp.cross(om, x))


class Lists(NamedTuple):
    """Neighbour lists of one build: ``fluid`` [Pf, K] neighbours of each fluid slot among all
    particles (sentinel P), ``wall`` [W, Kw] fluid neighbours (sentinel Pf) of the wall
    particles ``wet`` [W] (indices into the walls, sentinel Pw; all walls unless
    ``Grid.max_wet_walls`` is set), the fluid positions ``x_ref`` [Pf, d] at the build,
    ``overflow`` [] bool, ``peak`` [4] int32 the sizes this build needed (fluid list, wall
    list, cell, wet walls)."""

    fluid: Any
    wall: Any
    wet: Any
    x_ref: Any
    overflow: Any
    peak: Any


def _radius(params: SPHParams):
    return 2.0 * params.h * (1.0 + params.skin)


def build_lists(params: SPHParams, sys: System, x, active) -> Lists:
    """Neighbour lists of radius 2h + skin at the positions x [P, d]."""
    nf = sys.n_fluid
    grid, radius = sys.grid, _radius(params)
    xf, af = x[:nf], active[:nf]
    fl, o1, p1 = search(grid, cell_table(grid, x, active), x, xf, af, radius, grid.max_neighbors,
                        jnp.arange(nf, dtype=jnp.int32))
    xw = x[nf:]
    pw = xw.shape[0]
    wl, o2, p2 = search(grid, cell_table(grid, xf, af), xf, xw, jnp.ones(pw, bool), radius,
                        grid.max_wall_neighbors)
    if 0 < grid.max_wet_walls < pw:
        wet = jnp.any(wl < nf, axis=1)
        idx = jnp.nonzero(wet, size=grid.max_wet_walls, fill_value=pw)[0].astype(jnp.int32)
        wl = jnp.concatenate([wl, jnp.full((1, wl.shape[1]), nf, wl.dtype)])[idx]
        n_wet = jnp.sum(wet).astype(jnp.int32)
        o2 = o2 | (n_wet > grid.max_wet_walls)
    else:
        idx = jnp.arange(pw, dtype=jnp.int32)
        n_wet = jnp.zeros((), jnp.int32)
    peak = jnp.stack([p1[0], p2[0], jnp.maximum(p1[1], p2[1]), n_wet])
    return Lists(fl, wl, idx, xf, o1 | o2, peak)


def _with_sentinel(table, far, rho_col: int):
    """Append the row that sentinel indices gather: far away, unit density, no mass."""
    row = jnp.zeros((1, table.shape[1]), table.dtype).at[0, 0].set(far).at[0, rho_col].set(1.0)
    return jnp.concatenate([table, row], axis=0)


def rates(params: SPHParams, sys: System, st: SPHState, lists: Lists, fs, gravity):
    """(dv/dt [Pf, d], drho/dt [Pf]) of the fluid slots (zero for inactive ones) and the
    wall pressure [Pw] (Adami et al. 2012); ``st`` holds the fluid slots only."""
    xf, vf, rhof, actf = st.x, st.v, st.rho, st.active
    nf, dim = xf.shape
    h, rho0, c0 = params.h, params.rho0, params.c0
    eta2 = 0.01 * h * h
    far = jnp.asarray(1e3, xf.dtype)
    b = body_force(fs, gravity)
    xw = sys.x0[nf:]
    pw = xw.shape[0]
    compact = lists.wet.shape[0] < pw
    xk = jnp.concatenate([xw, jnp.full((1, dim), far, xw.dtype)])[lists.wet] if compact else xw
    pf = tait_pressure(rhof, rho0, c0)
    on = actf.astype(xf.dtype)

    # Adami wall pressure: extrapolated from the fluid neighbours, with the body force at rest
    tf = _with_sentinel(jnp.concatenate([xf, pf[:, None], rhof[:, None], on[:, None]], 1), far, dim + 1)
    g = tf[lists.wall]  # [W, Kw, d + 3]: x, p, rho, present
    rkj = xk[:, None, :] - g[..., :dim]
    r = jnp.sqrt(jnp.sum(rkj * rkj, axis=-1))
    w = jnp.where((g[..., dim + 2] > 0) & (r < 2.0 * h), wendland_w(r, h, dim), 0.0)
    bw = b[None, :] + _fictitious(fs, xk, jnp.zeros_like(xk), dim)
    sum_w = jnp.sum(w, axis=1)
    num = jnp.sum(w * (g[..., dim] + g[..., dim + 1] * jnp.sum(bw[:, None, :] * rkj, axis=-1)), axis=1)
    p_wall = jnp.maximum(jnp.where(sum_w > 0, num / jnp.where(sum_w > 0, sum_w, 1.0), 0.0), 0.0)
    if compact:  # walls without fluid within 2h + skin have no pressure
        p_wall = jnp.zeros(pw, p_wall.dtype).at[lists.wet].set(p_wall, mode="drop")
    rho_wall = tait_density(p_wall, rho0, c0)

    # fluid rows: momentum and continuity over fluid and wall neighbours
    m_on = sys.mass * jnp.concatenate([on, jnp.ones_like(p_wall)])
    fl = sys.is_fluid.astype(xf.dtype)
    cols = [jnp.concatenate([xf, xw]), jnp.concatenate([vf, jnp.zeros_like(xw)]),
            jnp.concatenate([pf / jnp.square(rhof), p_wall / jnp.square(rho_wall)])[:, None],
            jnp.concatenate([rhof, rho_wall])[:, None], m_on[:, None], fl[:, None]]
    ta = _with_sentinel(jnp.concatenate(cols, 1), far, 2 * dim + 1)
    gj = ta[lists.fluid]  # [Pf, K, 2 d + 4]: x, v, p / rho^2, rho, mass (0: absent), fluid
    xj, vj = gj[..., :dim], gj[..., dim:2 * dim]
    prj, rhoj, mj, flj = gj[..., 2 * dim], gj[..., 2 * dim + 1], gj[..., 2 * dim + 2], gj[..., 2 * dim + 3]
    rij = xf[:, None, :] - xj
    r2 = jnp.sum(rij * rij, axis=-1)
    r = jnp.sqrt(r2)
    fgrad = jnp.where((mj > 0) & (r < 2.0 * h), wendland_grad_factor(r, h, dim), 0.0)
    grad = fgrad[..., None] * rij  # [Pf, K, d]
    rhoi = rhof[:, None]
    vij = vf[:, None, :] - vj
    coef = -mj * ((pf / jnp.square(rhof))[:, None] + prj)
    mu = jnp.sum(vij * rij, axis=-1) / (r2 + eta2)
    visc_art = mj * params.alpha * c0 * h * mu / (0.5 * (rhoi + rhoj))  # -m_j Pi_ij
    rdotg = fgrad * r2  # r_ij . grad W <= 0
    lam = mj * (rhoi + rhoj) * params.nu / (rhoi * rhoj) * rdotg / (r2 + eta2)
    acc = jnp.sum((coef + visc_art * flj)[..., None] * grad + (lam * flj)[..., None] * vij, axis=1)
    acc = acc + b[None, :] + _fictitious(fs, xf, vf, dim)
    # density difference minus its hydrostatic part (Fourtakas et al. 2019), so that the
    # diffusion leaves a hydrostatic column alone
    bf = b[None, :] + _fictitious(fs, xf, jnp.zeros_like(xf), dim)
    d_hyd = -jnp.sum(bf[:, None, :] * rij, axis=-1) * rho0 / (c0 * c0)
    diff = 2.0 * (rhoj - rhoi - d_hyd) * (-rdotg) / (r2 + eta2)
    mrj = mj / rhoj
    drho = rhof * jnp.sum(mrj * jnp.sum(vij * grad, axis=-1), axis=1)
    drho = drho + params.delta * h * c0 * jnp.sum(mrj * diff * flj, axis=1)
    return jnp.where(actf[:, None], acc, 0.0), jnp.where(actf, drho, 0.0), p_wall


def _lost(sys: System, st: SPHState, t):
    """Remove fluid particles outside the neighbour grid's box (``st`` holds the fluid slots)."""
    g = sys.grid
    lo = jnp.asarray(g.lower, st.x.dtype)
    hi = lo + jnp.asarray(g.shape, st.x.dtype) * g.cell
    out = st.active & jnp.any((st.x < lo[None, :]) | (st.x > hi[None, :]), axis=1)
    return st._replace(active=st.active & ~out, lost_time=jnp.where(out, t, st.lost_time))


def _spill(sys: System, st: SPHState, t, fs, dx):
    """Mark fluid particles that left the cup over the rim, then remove those that left the
    grid's box any other way (``_lost``); ``st`` holds the fluid slots."""
    x = st.x
    dim = x.shape[1]
    if dim == 2:
        return _lost(sys, st, t)
    rxy = jnp.sqrt(jnp.sum(jnp.square(x[:, :2]), axis=1))
    zc = jnp.clip(x[:, 2], 0.0, sys.h_cup)
    r_in = sys.r_bottom + (sys.r_top - sys.r_bottom) * zc / sys.h_cup
    out = st.active & (rxy > r_in + 0.5 * dx) & (x[:, 2] >= sys.h_cup - 0.5 * dx)
    pos_w = fs.pos[None, :] + x @ fs.rot.T
    vel_w = fs.vel[None, :] + (jnp.cross(jnp.broadcast_to(fs.omega[None, :], x.shape), x) + st.v) @ fs.rot.T
    st = SPHState(
        st.x, st.v, st.rho, st.active & ~out,
        jnp.where(out, t, st.spill_time),
        jnp.where(out[:, None], pos_w, st.spill_pos),
        jnp.where(out[:, None], vel_w, st.spill_vel),
        st.lost_time,
    )
    return _lost(sys, st, t)


def _fluid_part(sys: System, st: SPHState) -> SPHState:
    return SPHState(*(a[:sys.n_fluid] for a in st))


def _full(sys: System, st: SPHState) -> SPHState:
    """The state of all particles from the fluid slots' (walls at rest, at rest density)."""
    nf = sys.n_fluid
    xw = sys.x0[nf:]
    z = jnp.zeros_like(xw)
    inf = jnp.full(xw.shape[0], jnp.inf, xw.dtype)
    cat = lambda a, b: jnp.concatenate([a, b])
    return SPHState(cat(st.x, xw), cat(st.v, z), cat(st.rho, sys.rho_init[nf:]),
                    cat(st.active, jnp.ones(xw.shape[0], bool)), cat(st.spill_time, inf),
                    cat(st.spill_pos, z), cat(st.spill_vel, z), cat(st.lost_time, inf))


def _block_records(params: SPHParams, sys: System, st: SPHState, t):
    """Records of one block from the fluid slots' state (all but overflow, rebuilds and peak)."""
    dim = st.x.shape[1]
    fluid = st.active
    wsum = jnp.maximum(jnp.sum(fluid), 1)
    com = jnp.sum(jnp.where(fluid[:, None], st.x, 0.0), axis=0) / wsum
    z = st.x[:, -1]
    zmax = jnp.max(jnp.where(fluid, z, -jnp.inf))
    if dim == 3:
        rxy = jnp.sqrt(jnp.sum(jnp.square(st.x[:, :2]), axis=1))
        zc = jnp.clip(z, 0.0, sys.h_cup)
        r_in = sys.r_bottom + (sys.r_top - sys.r_bottom) * zc / sys.h_cup
        near = fluid & (rxy > r_in - 1.5 * params.dx)
        zwall = jnp.max(jnp.where(near, z, -jnp.inf))
    else:
        zwall = zmax
    nsp = jnp.sum(jnp.isfinite(st.spill_time))
    vmax = jnp.max(jnp.where(fluid, jnp.sqrt(jnp.sum(st.v * st.v, axis=1)), 0.0))
    xf = jnp.max(jnp.where(fluid, st.x[:, 0], -jnp.inf))
    return t, com, zmax, zwall, nsp, vmax, xf, jnp.sum(jnp.isfinite(st.lost_time))


def simulate(params: SPHParams, sys: System, motion: ContainerMotion, n_blocks: int, record_every: int = 10,
             rebuild: int | None = None) -> SPHResult:
    """Run n_blocks x record_every steps from rest, one record per block.

    Neighbour lists: with ``rebuild=None`` (default) they are rebuilt before any step at which
    a fluid particle has moved more than half the skin since the last build, so no pair within
    the support 2h is ever missed (``skin_ok`` is True by construction; ``n_rebuilds`` counts
    the builds). ``rebuild=n`` rebuilds every n steps instead and ``skin_ok`` reports whether
    that stayed within the skin (a run with ``skin_ok`` False may have missed neighbours, and
    its results must not be used).

    ``sys`` is one system or several stacked along a leading axis (``stack_systems``); a
    stack runs as one batch whose lists are rebuilt together, and every result has the batch
    axis first (as under vmap). ``jax.vmap(simulate, (None, 0, None, None, None))`` gives the
    same numbers but rebuilds at every step (vmap turns the rebuild decision into a select):
    pass the stack instead."""
    batched = sys.x0.ndim == 3
    dtype = sys.x0.dtype
    params = jax.tree_util.tree_map(lambda a: jnp.asarray(a, dtype), params)
    motion = jax.tree_util.tree_map(lambda a: jnp.asarray(a, dtype), motion)
    dt = params.dt
    half_skin = params.h * params.skin  # half of the skin 2 h skin
    gravity = motion.gravity
    n_steps = n_blocks * record_every
    ts = jnp.arange(n_steps + 1, dtype=dtype) * dt
    fs_all = jax.vmap(sample, (None, 0))(motion, ts)
    now = jax.tree_util.tree_map(lambda a: a[:-1].reshape((n_blocks, record_every) + a.shape[1:]), fs_all)
    nxt = jax.tree_util.tree_map(lambda a: a[1:].reshape((n_blocks, record_every) + a.shape[1:]), fs_all)
    tb = ts[1:].reshape(n_blocks, record_every)

    bmap = (lambda f, axes: jax.vmap(f, axes)) if batched else (lambda f, axes: f)
    build = bmap(lambda sy, st: build_lists(params, sy, _full(sy, st).x, _full(sy, st).active), (0, 0))

    def advance(sy, st, lists, fs, fs1, t1):
        acc, drho, _ = rates(params, sy, st, lists, fs, gravity)
        v = st.v + dt * acc
        x = st.x + dt * jnp.where(st.active[:, None], v, 0.0)
        st = st._replace(x=x, v=v, rho=st.rho + dt * drho)
        return _spill(sy, st, t1, fs1, params.dx)

    advance_b = bmap(advance, (0, 0, 0, None, None, None))
    disp_b = bmap(lambda st, lists: jnp.max(jnp.where(st.active, jnp.sum(jnp.square(st.x - lists.x_ref), axis=1), 0.0)),
                  (0, 0))
    records_b = bmap(lambda sy, st, t: _block_records(params, sy, st, t), (0, 0, None))

    # overflow and peak sizes are kept per member of a stack (shapes [] / [4], or [nb] / [nb, 4])
    def step(c, xs):
        st, lists, k, n_reb, over, peak, d2max = c
        fs, fs1, t1 = xs
        d2 = jnp.max(disp_b(st, lists))
        need = d2 > half_skin * half_skin if rebuild is None else (k > 0) & (k % rebuild == 0)
        lists = jax.lax.cond(need, lambda: build(sys, st), lambda: lists)
        d2 = jnp.where(need, 0.0, d2)
        over = over | lists.overflow
        peak = jnp.maximum(peak, lists.peak)
        st = advance_b(sys, st, lists, fs, fs1, t1)
        return (st, lists, k + 1, n_reb + need.astype(jnp.int32), over, peak, jnp.maximum(d2max, d2)), None

    def block(c, xs):
        st, lists, k, n_reb, _over, _peak, d2max = c
        # the block's flags start from the lists in use at its start
        c, _ = jax.lax.scan(step, (st, lists, k, n_reb, lists.overflow, lists.peak, d2max), xs)
        rec = records_b(sys, c[0], xs[2][-1])
        return c, rec + (c[4], c[3] - n_reb, c[5])

    st0 = bmap(lambda sy: _fluid_part(sy, initial_state(sy)), (0,))(sys)
    lists0 = build(sys, st0)
    c0 = (st0, lists0, jnp.zeros((), jnp.int32), jnp.ones((), jnp.int32), lists0.overflow, lists0.peak,
          jnp.zeros((), dtype))
    c, rec = jax.lax.scan(block, c0, (now, nxt, tb))
    st, _lists, _k, n_reb, _over, _peak, d2max = c
    t, com, zmax, zwall, nsp, vmax, xf, n_lost, overflow, reb, peak = rec
    skin_ok = d2max <= half_skin * half_skin
    if batched:
        nb = sys.x0.shape[0]
        bc = lambda a: jnp.broadcast_to(a, (nb,) + a.shape)
        sw = lambda a: jnp.swapaxes(a, 0, 1)  # [B, nb, ...] -> [nb, B, ...]
        records = Records(bc(t), sw(com), sw(zmax), sw(zwall), sw(nsp), sw(vmax), sw(overflow), sw(xf), bc(reb),
                          sw(n_lost), sw(peak))
        return SPHResult(jax.vmap(_full)(sys, st), records, bc(dt), bc(skin_ok), bc(n_reb))
    records = Records(t, com, zmax, zwall, nsp, vmax, overflow, xf, reb, n_lost, peak)
    return SPHResult(_full(sys, st), records, dt, skin_ok, n_reb)


def landing_points(st: SPHState, ground: float = 0.0, g: float = 9.81):
    """[P, 3] where each spilled particle lands on the plane z_world = ground after a
    ballistic flight from its spill position and velocity (NaN for particles not spilled)."""
    p, v = st.spill_pos, st.spill_vel
    dz = p[:, 2] - ground
    tau = (v[:, 2] + jnp.sqrt(jnp.maximum(v[:, 2] ** 2 + 2.0 * g * dz, 0.0))) / g
    land = jnp.concatenate([p[:, :2] + v[:, :2] * tau[:, None], jnp.full((p.shape[0], 1), ground, p.dtype)], axis=1)
    return jnp.where(jnp.isfinite(st.spill_time)[:, None], land, jnp.nan)


def pressure(params: SPHParams, st: SPHState):
    """[P] Tait pressure of the particles' densities (Pa)."""
    return tait_pressure(st.rho, params.rho0, params.c0)
