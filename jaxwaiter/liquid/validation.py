"""Reference set-ups of the SPH validation (used by the tests, the notebook and scripts).

- ``hydrostatic_column_2d``: a still 2-D water column; pressure vs rho g (H - y).
- ``dam_break_2d``: the collapse of a 2-D column a x 2a (Martin & Moyce 1952, n^2 = 2);
  front Z = x / a against T = t sqrt(2 g / a), data below.
- ``sloshing_frequency``: the first sloshing mode in a container (cylinder or cone) excited
  by a short lateral acceleration pulse; frequency of the liquid's centre of mass.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

from . import geometry, motion, sph
from .analysis import damped_sine_frequency

MARTIN_MOYCE_N2_2 = np.array(
    [[0.832, 1.217], [1.219, 1.474], [1.997, 2.292], [2.547, 2.995], [3.345, 4.134]]
)
"""Martin & Moyce (1952), Phil. Trans. R. Soc. A 244, Fig. 3, n^2 = 2, a = 2.25 in:
columns T = t sqrt(2 g / a), Z = x / a (front from the back wall), as tabulated in PySPH's
examples/db_exp_data.py."""


def _run(par, sy, mo, t_end, rebuild_every):
    nb = math.ceil(t_end / float(par.dt) / rebuild_every)
    return jax.jit(sph.simulate, static_argnums=(3, 4))(par, sy, mo, nb, rebuild_every)


def hydrostatic_column_2d(height=0.1, width=0.05, dx=0.005, t_end=0.3, alpha=0.1):
    """Run a still column; returns (y [Pf], p [Pf], result)."""
    par = sph.SPHParams(dx=dx, c0=10.0 * math.sqrt(9.81 * height), alpha=alpha)
    parts = geometry.box_particles_2d(width, 1.5 * height, width, height, dx)
    sy = sph.make_system(parts, par, lower=(-4 * dx, -4 * dx), upper=(width + 4 * dx, 1.5 * height), fill_height=height)
    res = _run(par, sy, motion.at_rest(2), t_end, 10)
    nf = len(parts.fluid)
    return np.asarray(res.state.x)[:nf, 1], np.asarray(sph.pressure(par, res.state))[:nf], res


def dam_break_2d(a=0.05, n=10, t_star_end=2.6, alpha=0.1, rebuild_every=3):
    """Martin & Moyce column a x 2a in a 4a wide tank, dx = a / n; returns (T [B], Z [B], result)."""
    dx = a / n
    par = sph.SPHParams(dx=dx, c0=10.0 * math.sqrt(2 * 9.81 * 2 * a), alpha=alpha)
    parts = geometry.box_particles_2d(4 * a, 2.5 * a, a, 2 * a, dx)
    sy = sph.make_system(parts, par, lower=(-4 * dx, -4 * dx), upper=(4 * a + 4 * dx, 2.6 * a))
    scale = math.sqrt(2 * 9.81 / a)
    res = _run(par, sy, motion.at_rest(2), t_star_end / scale, rebuild_every)
    tt = np.asarray(res.records.t) * scale
    z = (np.asarray(res.records.x_front) + dx / 2) / a
    return tt, z, res


def pulse_motion(acc=1.5, duration=0.04, t_end=1.0, dt=0.005):
    """Container at rest but for a lateral (+x) acceleration ``acc`` during ``duration``."""
    m = math.ceil(t_end / dt) + 2
    t = np.arange(m) * dt
    a = np.zeros((m, 3))
    a[t < duration, 0] = acc
    eye = np.stack([np.eye(3)] * m)
    z = np.zeros((m, 3))
    return motion.from_arrays(dt, eye, z, z, a, z, z, [0.0, 0.0, -9.81])


def sloshing_frequency(cup: geometry.ConicalCup, fill: float, dx: float, t_end: float = 0.33,
                       window=(0.05, None), alpha=0.1, c0=None, acc=1.5):
    """First-mode frequency (Hz) of the liquid in ``cup`` filled to ``fill`` after a lateral
    pulse (fit of the centre of mass x over ``window``); returns (f_hz, t, com_x, result).
    Walls are built up to 1.6 fill (enough for the small pulse)."""
    parts = geometry.cup_particles(cup, fill, dx, wall_top=min(1.6 * fill, cup.h_cup))
    c0 = 10.0 * math.sqrt(9.81 * fill) * 1.1 if c0 is None else c0
    par = sph.SPHParams(dx=dx, c0=c0, alpha=alpha)
    r = cup.r_top + 4 * dx
    sy = sph.make_system(parts, par, lower=(-r, -r, -4 * dx), upper=(r, r, 1.7 * fill + 2 * dx), cup=cup, fill_height=fill)
    res = _run(par, sy, pulse_motion(acc, 0.04, t_end + 0.1), t_end, 10)
    t = np.asarray(res.records.t)
    cx = np.asarray(res.records.com)[:, 0]
    hi = t_end if window[1] is None else window[1]
    sel = (t >= window[0]) & (t <= hi)
    return damped_sine_frequency(t[sel], cx[sel]), t, cx, res


def stack_fillings(cup: geometry.ConicalCup, fills, dx: float, par: sph.SPHParams, upper_z=None, dtype=jnp.float32,
                   wet_wall_fraction: float | None = None, capacity: float = 1.0):
    """Systems for several filling heights padded to one particle count and stacked for vmap
    (walls up to the rim); returns (System with a leading axis, fluid counts).
    The grid's box reaches 4 dx beyond the outer wall and, by default, 50 mm above the rim
    (``upper_z``): fluid leaving it is lost (``sph``), so splashes above the rim stay in.
    ``wet_wall_fraction``: the wall pressure is computed for at most this fraction of the
    wall particles (``make_system``'s ``max_wet_walls``; default all). ``capacity``: factor on
    the default list and cell sizes (``make_system``)."""
    fluids = [geometry.cup_fluid(cup, float(h), dx, float(par.rho0)) for h in fills]
    nmax = max(len(f[0]) for f in fluids)
    wall = geometry.cup_walls(cup, dx)
    r = cup.r_top + 4 * dx
    top = cup.h_cup + 0.05 if upper_z is None else upper_z
    wet = None if wet_wall_fraction is None else max(1, math.ceil(wet_wall_fraction * len(wall)))
    systems = [
        sph.make_system(geometry.Particles(f, wall, m, dx), par, lower=(-r, -r, -4 * dx), upper=(r, r, top),
                        fill_height=float(h), cup=cup, n_fluid_max=nmax, max_wet_walls=wet,
                        capacity=capacity, dtype=dtype)
        for (f, m), h in zip(fluids, fills)
    ]
    return sph.stack_systems(systems), [len(f[0]) for f in fluids]
