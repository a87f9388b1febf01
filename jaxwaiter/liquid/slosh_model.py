"""Equivalent mechanical model of the first sloshing mode for spatial motion.

Two orthogonal mass-spring modes (equivalently a linearised spherical pendulum of length
L = g / omega^2) of the slosh mass m1, in the cup frame C (x, y horizontal on the tray,
z up the cup axis, origin at the centre of the inner bottom, which stands on the tray):

    xs'' + 2 zeta omega xs' + omega^2 (s_z / g) xs = -s_xy            xs = (x1, y1) [2] (m)

with s = R^T (a_P - g) [3] the specific force ("accelerometer reading") at the slosh mass's
rest point P = (0, 0, h1) in C, from the tray's 3-D acceleration and rotation (``drive``;
alpha x r and omega x (omega x r) at P are in a_P, Coriolis of the slosh mass is neglected; ``trajectory.specific_force``).
s_z / g makes the pendulum's stiffness follow the vertical specific force.

Parameters (linear potential-flow theory, first antisymmetric mode xi = 1.8412 of an upright
cylinder of radius R and depth h; Abramson (ed.), NASA SP-106 (1966), ch. 6; Ibrahim,
Liquid Sloshing Dynamics (2005), sec. 7.2):
    omega^2 = (g xi / R) tanh(xi h / R)
    m1 = m_liquid * 2 R tanh(xi h / R) / (xi (xi^2 - 1) h)
    h1 = h/2 - (2 R / xi) tanh(xi h / (2R)) above the liquid's centre of mass (same sources;
         only the slosh reaction's moment uses it).
Free-surface height at the wall: the first mode's surface is A J1(xi r / R) / J1(xi) cos(theta);
equating the liquid's horizontal first moment rho int x eta dA = rho pi A R^3 J2(xi) / (xi J1(xi))
with m1 xs gives A = G |xs| with G = 2 tanh(xi h / R) J1(xi) / ((xi^2 - 1) J2(xi))
(so that for a steady lateral acceleration a the rim rises by 2/(xi^2 - 1) a R / g = 0.837 a R / g,
the first-mode share of the exact plane tilt a R / g).
Damping: viscous boundary layer, zeta = 0.83 sqrt(nu / sqrt(g R^3)) (Abramson 1966, deep fill).

Conical cup (approximation): the equivalent upright cylinder with the free-surface radius
R = r(h) and the same liquid volume (depth h_eq = V / (pi R^2)); for the paper's cup the wall
is only 8.4 deg from vertical, where this is the usual engineering approximation (cf. Dodge,
The New "Dynamic Behavior of Liquids in Moving Containers", SwRI 2000, ch. 1; exact
truncated-cone results: Gavrilyuk et al., J. Fluid Mech. 2005). It is checked against the SPH
of the same cup (tests/test_slosh_model.py).

Shapes: slosh state z = (xs, xs') [4]; drive s [3]; trajectories [T, ...].
"""

from __future__ import annotations

import math
from typing import Any

import jax
import jax.numpy as jnp
from scipy.special import jv

from .._pytree import pytree_dataclass
from .geometry import ConicalCup

XI1 = 1.8412
"""First zero of J1': the first antisymmetric sloshing mode of an upright cylinder."""


@pytree_dataclass
class SloshModel:
    """Parameters of the first-mode mechanical model of one filled cup (SI units)."""

    omega: Any
    """[] natural angular frequency at s_z = g (rad/s)."""
    zeta: Any
    """[] damping ratio (-)."""
    m_liquid: Any
    """[] liquid mass (kg)."""
    m_slosh: Any
    """[] sloshing mass m1 (kg)."""
    h_slosh: Any
    """[] height of the slosh mass above the inner bottom (m)."""
    h_com: Any
    """[] height of the liquid's centre of mass above the inner bottom, at rest (m)."""
    rim_gain: Any
    """[] free-surface rise at the wall per metre of slosh-mass displacement (-)."""
    fill: Any
    """[] filling height h (m)."""
    h_cup: Any
    """[] rim height (m)."""
    g: Any = 9.81
    """[] reference gravity of omega (m/s^2)."""


def cylinder_frequency(radius, depth, g: float = 9.81):
    """First sloshing angular frequency (rad/s) of an upright cylinder (linear theory)."""
    return jnp.sqrt(g * XI1 / radius * jnp.tanh(XI1 * depth / radius))


def cylinder_model(radius: float, depth: float, h_cup: float, nu: float = 1e-6, rho: float = 1000.0,
                   g: float = 9.81) -> SloshModel:
    """The model for an upright cylinder of ``radius`` filled to ``depth``."""
    if radius <= 0 or depth <= 0:
        raise ValueError(f"cylinder radius = {radius}, depth = {depth} are invalid: both > 0")
    th = math.tanh(XI1 * depth / radius)
    m = rho * math.pi * radius**2 * depth
    m1 = m * 2.0 * radius * th / (XI1 * (XI1**2 - 1.0) * depth)
    h1 = depth / 2.0 + depth / 2.0 - (2.0 * radius / XI1) * math.tanh(XI1 * depth / (2.0 * radius))
    gain = 2.0 * th * jv(1, XI1) / ((XI1**2 - 1.0) * jv(2, XI1))
    zeta = 0.83 * math.sqrt(nu / math.sqrt(g * radius**3))
    return SloshModel(float(cylinder_frequency(radius, depth, g)), zeta, m, m1, max(h1, 0.0), depth / 2.0,
                      float(gain), depth, h_cup, g)


def cup_model(cup: ConicalCup, fill: float, nu: float = 1e-6, rho: float = 1000.0, g: float = 9.81) -> SloshModel:
    """The model for the conical cup filled to ``fill`` (equivalent cylinder, module doc)."""
    cup.check_fill(fill)
    r_s = float(cup.radius(fill))
    vol = cup.volume(fill)
    h_eq = vol / (math.pi * r_s**2)
    base = cylinder_model(r_s, h_eq, cup.h_cup, nu, rho, g)
    # centre of mass of the cone frustum liquid
    r0 = cup.r_bottom
    k = (cup.r_top - cup.r_bottom) / cup.h_cup
    zz = jnp.linspace(0.0, fill, 401)
    area = (r0 + k * zz) ** 2
    h_com = float(jnp.trapezoid(area * zz, zz) / jnp.trapezoid(area, zz))
    h1 = base.h_slosh + (fill - h_eq)  # same depth below the free surface as in the cylinder
    return SloshModel(base.omega, base.zeta, rho * vol, base.m_slosh, h1, h_com, base.rim_gain, fill, cup.h_cup, g)


def slosh_rhs(model: SloshModel, z, s):
    """dz/dt [4] of the slosh state z = (xs, xs') [4] under the specific force s [3] (C frame)."""
    x, v = z[:2], z[2:]
    w = model.omega
    acc = -2.0 * model.zeta * w * v - w * w * (s[2] / model.g) * x - s[:2]
    return jnp.concatenate([v, acc])


def rk4_interval(model: SloshModel, z, s_a, s_b, dt, substeps: int = 1):
    """Slosh state [4] one sample interval dt after z [4], the drive going linearly from s_a to
    s_b [3] (``substeps`` classical RK4 steps)."""
    h = dt / substeps

    def sub(z, i):
        t0 = i / substeps
        t1 = (i + 0.5) / substeps
        t2 = (i + 1.0) / substeps
        sa, sm, sb = (s_a + t * (s_b - s_a) for t in (t0, t1, t2))
        k1 = slosh_rhs(model, z, sa)
        k2 = slosh_rhs(model, z + 0.5 * h * k1, sm)
        k3 = slosh_rhs(model, z + 0.5 * h * k2, sm)
        k4 = slosh_rhs(model, z + h * k3, sb)
        return z + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4), None

    z, _ = jax.lax.scan(sub, z, jnp.arange(substeps), unroll=True)  # a few steps: unrolled, XLA fuses them
    return z


def simulate(model: SloshModel, s_traj, dt, z0=None, substeps: int = 1):
    """Slosh states [T, 4] under specific forces s_traj [T, 3] sampled every dt (RK4 with the
    drive interpolated linearly, ``substeps`` steps per sample, ``rk4_interval``).
    Differentiable in everything."""
    z0 = jnp.zeros(4, s_traj.dtype) if z0 is None else z0

    def interval(z, ss):
        z = rk4_interval(model, z, ss[0], ss[1], dt, substeps)
        return z, z

    _, zs = jax.lax.scan(interval, z0, (s_traj[:-1], s_traj[1:]))
    return jnp.concatenate([z0[None, :], zs], axis=0)


def rim_height(model: SloshModel, z):
    """Free-surface height (m) at the wall, highest azimuth: h + G |xs| (state z [..., 4])."""
    return model.fill + model.rim_gain * jnp.sqrt(jnp.sum(jnp.square(z[..., :2]), axis=-1) + 1e-12)


def slosh_wrench(model: SloshModel, z, s):
    """[6] extra force and moment (about the footprint centre, C = tray axes) the tray exerts on
    the cup because the slosh mass moves: (m1 xs'', 0) and xs x m1 s + h1 e_z x m1 xs''."""
    acc = slosh_rhs(model, z, s)[2:]
    f = model.m_slosh * jnp.concatenate([acc, jnp.zeros(1, acc.dtype)])
    r = jnp.concatenate([z[:2], jnp.zeros(1, z.dtype)])
    h1 = jnp.stack([jnp.zeros((), z.dtype), jnp.zeros((), z.dtype), jnp.asarray(model.h_slosh, z.dtype)])
    mom = jnp.cross(r, model.m_slosh * s) + jnp.cross(h1, f)
    return jnp.concatenate([f, mom])


def natural_frequency_hz(model: SloshModel) -> float:
    """f1 = omega / (2 pi) (Hz) at s_z = g."""
    return float(model.omega) / (2.0 * math.pi)
