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
- Symplectic (semi-implicit) Euler time stepping with a fixed step dt = 0.2 h / c0, in
  blocks of ``rebuild_every`` steps sharing one neighbour list of radius 2h + skin
  (``neighbors``; the skin is checked against the largest speed and reported).
- Spill: a fluid particle leaves the cup when it is outside the inner wall radius at or above
  the rim (z >= h_cup); its time, world position and world velocity are recorded, it is
  removed from the simulation, and its landing point follows from a ballistic flight to the
  ground plane z_world = ``ground`` (``landing_points``).

float32: the SPH runs in float32 on purpose (GPU throughput; memory). Positions live in a
0.1 m box, so float32 resolves 1e-8 m, far below dx ~ 1e-3 m; the method's own errors (weak
compressibility ~1 %, kernel discretisation) dominate its rounding by orders of magnitude.
Pass dtype=jnp.float64 to ``make_system`` for a float64 run.

Shapes: P = Pf + Pw particles (fluid first, then walls), d = 2 or 3 dimensions; state x, v
[P, d], rho [P]; records per block [B, ...] with B = n_steps / rebuild_every.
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
from .neighbors import Grid, make_grid, neighbor_list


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


class SPHState(NamedTuple):
    """Evolving state: positions ``x`` [P, d], velocities ``v`` [P, d] (container frame),
    densities ``rho`` [P], ``active`` [P] (fluid still in the cup, and walls), spill records
    ``spill_time`` [P] (inf if not spilled), ``spill_pos`` / ``spill_vel`` [P, d] (world)."""

    x: Any
    v: Any
    rho: Any
    active: Any
    spill_time: Any
    spill_pos: Any
    spill_vel: Any


class Records(NamedTuple):
    """Per block of steps: time ``t`` [B], fluid centre of mass ``com`` [B, d] (C frame),
    highest fluid particle ``z_max`` [B] (m, C frame), its height at the wall ``z_wall`` [B]
    (highest fluid particle within 1.5 dx of the wall), particles spilled so far
    ``n_spilled`` [B], largest speed ``v_max`` [B] (m/s), neighbour overflow ``overflow`` [B],
    largest first coordinate of a fluid particle ``x_front`` [B] (m, e.g. a dam-break front)."""

    t: Any
    com: Any
    z_max: Any
    z_wall: Any
    n_spilled: Any
    v_max: Any
    overflow: Any
    x_front: Any


class SPHResult(NamedTuple):
    """Final ``state``, the ``records``, the time step ``dt`` and ``skin_ok`` (the largest
    relative displacement in a block stayed within the neighbour-list skin)."""

    state: SPHState
    records: Records
    dt: Any
    skin_ok: Any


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
                max_per_cell: int | None = None, max_neighbors: int | None = None, dtype=jnp.float32) -> System:
    """Assemble a ``System`` from host particles. The fluid starts at hydrostatic density for
    a free surface at ``fill_height`` (default: the top fluid particle + dx/2). ``n_fluid_max``
    pads the fluid block with inactive particles so that systems of different fillings stack
    (``stack_systems``) for vmap. ``lower``/``upper``: the neighbour grid's box (C frame)."""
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
    kc = max_per_cell or math.ceil(1.8 * dens) + 4
    kn = max_neighbors or math.ceil((math.pi if d == 2 else 4.0 * math.pi / 3.0) * dens * 1.35) + 4
    grid = make_grid(lower, upper, radius, kc, kn)
    f = lambda a: jnp.asarray(a, dtype)
    inf = float("inf")
    return System(
        f(x0), f(rho), f(mass), jnp.asarray(is_fluid), jnp.asarray(on),
        f(cup.r_bottom if cup else inf), f(cup.r_top if cup else inf), f(cup.h_cup if cup else inf), grid,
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
    return SPHState(sys.x0, z, sys.rho_init, active, inf, z, z)


def _cross(a, b):
    return jnp.cross(a, b)


def _fictitious(fs, x, v, dim: int):
    """[P, d] -alpha x r - 2 omega x v - omega x (omega x r) (zero in 2-D)."""
    if dim == 2:
        return jnp.zeros_like(x)
    om = jnp.broadcast_to(fs.omega[None, :], x.shape)
    al = jnp.broadcast_to(fs.alpha[None, :], x.shape)
    return -_cross(al, x) - 2.0 * _cross(om, v) - _cross(om, _cross(om, x))


def rates(params: SPHParams, sys: System, st: SPHState, nbr, fs, gravity):
    """(dv/dt [P, d], drho/dt [P]) of all particles (zero for walls and inactive ones)."""
    x, v, rho = st.x, st.v, st.rho
    p_n, dim = x.shape
    h, rho0, c0 = params.h, params.rho0, params.c0
    eta2 = 0.01 * h * h
    j = jnp.minimum(nbr, p_n - 1)
    rij = x[:, None, :] - x[j]
    r2 = jnp.sum(rij * rij, axis=-1)
    r = jnp.sqrt(r2)
    ok = (nbr < p_n) & st.active[j] & st.active[:, None] & (r < 2.0 * h)
    w = jnp.where(ok, wendland_w(r, h, dim), 0.0)
    fgrad = jnp.where(ok, wendland_grad_factor(r, h, dim), 0.0)
    grad = fgrad[..., None] * rij  # [P, K, d]
    fl_j = sys.is_fluid[j]
    fl_i = sys.is_fluid
    b = body_force(fs, gravity)
    b_all = b[None, :] + _fictitious(fs, x, jnp.zeros_like(x), dim)  # body force at rest (walls)

    # Adami wall pressure: extrapolated from the fluid neighbours, with the body force
    p = tait_pressure(rho, rho0, c0)
    wf = w * fl_j
    sum_w = jnp.sum(wf, axis=1)
    hyd = jnp.sum(wf * rho[j] * jnp.sum(b_all[:, None, :] * rij, axis=-1), axis=1)
    p_wall = jnp.where(sum_w > 0, (jnp.sum(wf * p[j], axis=1) + hyd) / jnp.where(sum_w > 0, sum_w, 1.0), 0.0)
    p_wall = jnp.maximum(p_wall, 0.0)
    p_eff = jnp.where(fl_i, p, p_wall)
    rho_eff = jnp.where(fl_i, rho, tait_density(p_wall, rho0, c0))

    pj, rhoj, mj = p_eff[j], rho_eff[j], sys.mass[j]
    vj = jnp.where(fl_j[..., None], v[j], 0.0)
    vij = v[:, None, :] - vj
    coef = -mj * (p_eff[:, None] / jnp.square(rho_eff[:, None]) + pj / jnp.square(rhoj))
    rhobar = 0.5 * (rho_eff[:, None] + rhoj)
    mu = jnp.sum(vij * rij, axis=-1) / (r2 + eta2)
    visc_art = mj * params.alpha * c0 * h * mu / rhobar  # -m_j Pi_ij, Pi = -alpha c h mu / rhobar
    rdotg = fgrad * r2  # r_ij . grad W <= 0
    lam = mj * (rho_eff[:, None] + rhoj) * params.nu / (rho_eff[:, None] * rhoj) * rdotg / (r2 + eta2)
    acc = jnp.sum((coef + visc_art * fl_j)[..., None] * grad, axis=1)
    acc = acc + jnp.sum((lam * fl_j)[..., None] * vij, axis=1)
    acc = acc + b[None, :] + _fictitious(fs, x, v, dim)

    drho = rho_eff * jnp.sum(mj / rhoj * jnp.sum(vij * grad, axis=-1), axis=1)
    # density difference minus its hydrostatic part (Fourtakas et al. 2019), so that the
    # diffusion leaves a hydrostatic column alone
    d_hyd = -rho0 * jnp.sum(b_all[:, None, :] * rij, axis=-1) * rho0 / (rho0 * c0 * c0)
    diff = 2.0 * (rhoj - rho_eff[:, None] - d_hyd) * (-rdotg) / (r2 + eta2)
    drho = drho + params.delta * h * c0 * jnp.sum(mj / rhoj * diff * fl_j, axis=1)
    live = (fl_i & st.active)
    return jnp.where(live[:, None], acc, 0.0), jnp.where(live, drho, 0.0)


def _spill(sys: System, st: SPHState, t, fs, dx):
    """Mark fluid particles that left the cup over the rim (or through the wall)."""
    x = st.x
    dim = x.shape[1]
    if dim == 2:
        return st
    rxy = jnp.sqrt(jnp.sum(jnp.square(x[:, :2]), axis=1))
    zc = jnp.clip(x[:, 2], 0.0, sys.h_cup)
    r_in = sys.r_bottom + (sys.r_top - sys.r_bottom) * zc / sys.h_cup
    out = sys.is_fluid & st.active & (rxy > r_in + 0.5 * dx) & (x[:, 2] >= sys.h_cup - 0.5 * dx)
    pos_w = fs.pos[None, :] + x @ fs.rot.T
    vel_w = fs.vel[None, :] + (jnp.cross(jnp.broadcast_to(fs.omega[None, :], x.shape), x) + st.v) @ fs.rot.T
    return SPHState(
        st.x, st.v, st.rho, st.active & ~out,
        jnp.where(out, t, st.spill_time),
        jnp.where(out[:, None], pos_w, st.spill_pos),
        jnp.where(out[:, None], vel_w, st.spill_vel),
    )


def simulate(params: SPHParams, sys: System, motion: ContainerMotion, n_blocks: int, rebuild_every: int = 10) -> SPHResult:
    """Run n_blocks x rebuild_every steps from rest. Pure JAX: jit / vmap over ``sys`` (and
    ``motion``), e.g. ``jax.vmap(simulate, (None, 0, None, None, None))`` over fillings."""
    dtype = sys.x0.dtype
    params = jax.tree_util.tree_map(lambda a: jnp.asarray(a, dtype), params)
    motion = jax.tree_util.tree_map(lambda a: jnp.asarray(a, dtype), motion)
    dt = params.dt
    dim = sys.x0.shape[1]
    radius = 2.0 * params.h * (1.0 + params.skin)
    gravity = motion.gravity

    def block(carry, b):
        st, t = carry
        nl = neighbor_list(sys.grid, st.x, st.active, radius)

        def step(c, _):
            st, t = c
            fs = sample(motion, t)
            acc, drho = rates(params, sys, st, nl.index, fs, gravity)
            v = st.v + dt * acc
            x = st.x + dt * jnp.where((sys.is_fluid & st.active)[:, None], v, 0.0)
            st = SPHState(x, v, st.rho + dt * drho, st.active, st.spill_time, st.spill_pos, st.spill_vel)
            st = _spill(sys, st, t + dt, sample(motion, t + dt), params.dx)
            return (st, t + dt), None

        (st, t), _ = jax.lax.scan(step, (st, t), jnp.arange(rebuild_every))
        fluid = sys.is_fluid & st.active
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
        rec = Records(t, com, zmax, zwall, nsp, vmax, nl.overflow, xf)
        return (st, t), rec

    st0 = initial_state(sys)
    (st, _), rec = jax.lax.scan(block, (st0, jnp.zeros((), sys.x0.dtype)), jnp.arange(n_blocks))
    skin = 2.0 * params.h * params.skin
    skin_ok = jnp.all(2.0 * rec.v_max * dt * rebuild_every < skin)
    return SPHResult(st, rec, dt, skin_ok)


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
