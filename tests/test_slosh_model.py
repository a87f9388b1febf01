"""The equivalent mechanical sloshing model (jaxwaiter.liquid.slosh_model)."""

import math

import jax.numpy as jnp
import numpy as np
from scipy.integrate import quad
from scipy.special import jv

from dataclasses import replace
from jaxwaiter.liquid import geometry, slosh_model, validation
from jaxwaiter.liquid.slosh_model import XI1


def test_quasi_static_rim_rise_is_first_mode_share_of_plane_tilt():
    """Steady lateral acceleration a: the model's rim rise equals the first Fourier-Bessel
    coefficient of the exact plane surface eta = (a / g) r cos(theta) at r = R, computed here
    by quadrature (independent of the model's first-moment derivation)."""
    R, h, a = 0.03, 0.04, 2.0
    m = replace(slosh_model.cylinder_model(R, h, 0.088), zeta=jnp.asarray(1.0))
    s = jnp.tile(jnp.asarray([a, 0.0, 9.81]), (400, 1))
    z = slosh_model.simulate(m, s, 0.005, substeps=2)
    rise = float(slosh_model.rim_height(m, z[-1])) - h
    num = quad(lambda r: r * jv(1, XI1 * r / R) * r, 0, R)[0]
    den = quad(lambda r: jv(1, XI1 * r / R) ** 2 * r, 0, R)[0]
    ref = (a / 9.81) * num / den * jv(1, XI1)
    assert abs(rise - ref) / ref < 1e-3, (rise, ref)
    assert abs(ref / (a * R / 9.81) - 2 / (XI1**2 - 1)) < 1e-3


def test_free_oscillation_frequency_and_vertical_stiffening():
    """Released from a displacement, the model oscillates at omega (and at omega sqrt(2) under
    a vertical specific force 2 g, the pendulum's stiffening)."""
    m = replace(slosh_model.cup_model(geometry.PAPER_CUP, 0.03), zeta=jnp.asarray(0.0))
    for sz, factor in ((9.81, 1.0), (19.62, math.sqrt(2.0))):
        s = jnp.tile(jnp.asarray([0.0, 0.0, sz]), (2001, 1))
        z = np.asarray(slosh_model.simulate(m, s, 5e-4, z0=jnp.asarray([1e-3, 0, 0, 0])))
        x = z[:, 0]
        up = np.where((x[:-1] < 0) & (x[1:] >= 0))[0]
        t_up = (up + x[up] / (x[up] - x[up + 1])) * 5e-4
        f = (len(t_up) - 1) / (t_up[-1] - t_up[0])
        assert abs(f - factor * slosh_model.natural_frequency_hz(m)) < 1e-3 * f


def test_model_frequency_matches_sph_first_mode_in_the_paper_cup():
    """The paper's conical cup filled to 26 mm: the model's first-mode frequency (equivalent
    cylinder) within 10 % of the 3-D SPH's measured first mode (dx = 5.4 mm, CPU)."""
    cup, h = geometry.PAPER_CUP, 0.026
    f_sph, _, _, _res = validation.sloshing_frequency(cup, h, 0.0054, t_end=0.33)
    f_model = slosh_model.natural_frequency_hz(slosh_model.cup_model(cup, h))
    assert abs(f_model - f_sph) / f_sph < 0.10, (f_model, f_sph)


def test_slosh_wrench_moment_of_displaced_mass():
    """At rest with the slosh mass displaced by x (no relative acceleration once the spring
    is balanced by s_x): extra force 0, moment x e_x times m1 g, i.e. M_y = -m1 g x."""
    m = slosh_model.cup_model(geometry.PAPER_CUP, 0.03)
    x = 2e-3
    w2 = float(m.omega) ** 2
    s = jnp.asarray([-w2 * x, 0.0, 9.81])  # the lateral force that holds x in balance
    w = np.asarray(slosh_model.slosh_wrench(m, jnp.asarray([x, 0.0, 0.0, 0.0]), s))
    np.testing.assert_allclose(w[:3], 0.0, atol=1e-12)
    np.testing.assert_allclose(w[3:], [0.0, -float(m.m_slosh) * 9.81 * x, 0.0], rtol=1e-9, atol=1e-12)
