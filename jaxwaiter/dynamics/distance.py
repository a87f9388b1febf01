"""Signed distances between a capsule (a segment with a radius) and the convex obstacle shapes:
spheres and capsules (segments with a radius) and boxes. Pure JAX (jit, vmap, grad); metres.

Every obstacle's signed distance phi(p) to a point p is convex in p, so along a segment
p(t) = a + t (b - a), t in [0, 1], phi(p(t)) is convex in t: a golden-section search finds the
closest point t* of the segment (to ``GOLDEN_STEPS`` steps, a bracket below 1e-8), and the
distance is phi(p(t*)) - r. The search runs on constant inputs (``stop_gradient``): by the
envelope theorem the first derivatives of the distance are exact; its second derivatives omit
the motion of t* (t* is held fixed)."""

from __future__ import annotations

import jax
import jax.numpy as jnp

GOLDEN_STEPS = 40
"""Golden-section steps of the closest-point search along a segment (bracket 0.618^40 < 1e-8)."""

_TINY = 1e-18


def _norm(x):
    """|x|, with a finite derivative at 0."""
    return jnp.sqrt(jnp.sum(x * x, axis=-1) + _TINY)


def point_segment_distance(p, a, b):
    """Distance [m] from point p [3] to the segment a-b [3] (a point where a = b)."""
    ab = b - a
    t = jnp.clip(jnp.dot(p - a, ab) / jnp.maximum(jnp.dot(ab, ab), _TINY), 0.0, 1.0)
    return _norm(p - (a + t * ab))


def point_box_signed_distance(p, center, rot, half_size):
    """Signed distance [m] from point p [3] to the box (centre [3], orientation ``rot`` [3, 3]
    of its axes in the world frame, half side lengths ``half_size`` [3]): negative inside."""
    d = rot.T @ (p - center)
    e = jnp.abs(d) - half_size
    return _norm(jnp.maximum(e, 0.0)) + jnp.minimum(jnp.max(e), 0.0)


def _closest_parameter(phi, a, b):
    """t in [0, 1] minimising the convex phi(a + t (b - a)) (golden section, constant inputs)."""
    a, b = jax.lax.stop_gradient(a), jax.lax.stop_gradient(b)
    g = (jnp.sqrt(5.0) - 1.0) / 2.0
    f = lambda t: phi(a + t * (b - a))  # noqa: E731

    def step(_, lh):
        lo, hi = lh
        x1, x2 = hi - g * (hi - lo), lo + g * (hi - lo)
        left = f(x1) <= f(x2)
        return jnp.where(left, lo, x1), jnp.where(left, x2, hi)

    zero = jnp.zeros((), a.dtype)
    lo, hi = jax.lax.fori_loop(0, GOLDEN_STEPS, step, (zero, zero + 1.0))
    cands = jnp.stack([zero, 0.5 * (lo + hi), zero + 1.0])
    vals = jax.vmap(f)(cands)
    return jax.lax.stop_gradient(cands[jnp.argmin(vals)])


def segment_distance(phi, a, b, radius):
    """Signed distance [m] from the capsule a-b (radius ``radius``) to the convex set whose
    signed point distance is ``phi``: min over the segment of phi, less the radius."""
    t = _closest_parameter(phi, a, b)
    return phi(a + t * (b - a)) - radius


def capsule_capsule_distance(a, b, radius, oa, ob, oradius):
    """Signed distance [m] between the capsules a-b (``radius``) and oa-ob (``oradius``); a
    sphere is a capsule with equal end points."""
    return segment_distance(lambda p: point_segment_distance(p, oa, ob), a, b, radius + oradius)


def capsule_box_distance(a, b, radius, center, rot, half_size):
    """Signed distance [m] between the capsule a-b (``radius``) and a box (``point_box_signed_distance``)."""
    return segment_distance(lambda p: point_box_signed_distance(p, center, rot, half_size), a, b, radius)
