"""Motion of the container frame C, sampled uniformly in time, as the SPH's driving input.

The liquid is simulated in C (non-inertial); the walls are at rest there. A sample holds the
world pose of C (``rot`` world <- C, ``pos``), the world velocity ``vel`` and acceleration
``acc`` of its origin, and its angular velocity ``omega`` and acceleration ``alpha`` in C
coordinates. The specific body force in C is b = rot^T (g - acc) (plus the rotational terms
the SPH adds per particle). For 2-D runs (d = 2) rot is [2, 2] and omega, alpha are unused.

Shapes: M samples, step ``dt``; rot [M, d, d], pos / vel / acc [M, d], omega / alpha [M, 3].
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax.numpy as jnp
import numpy as np

from .._pytree import pytree_dataclass


@pytree_dataclass
class ContainerMotion:
    """Uniformly sampled motion of the container frame C (see the module doc)."""

    dt: Any
    """[] sample step (s)."""
    rot: Any
    """[M, d, d] world <- C rotation."""
    pos: Any
    """[M, d] world position of C's origin (m)."""
    vel: Any
    """[M, d] world velocity of C's origin (m/s)."""
    acc: Any
    """[M, d] world acceleration of C's origin (m/s^2)."""
    omega: Any
    """[M, 3] angular velocity of C, C coordinates (rad/s)."""
    alpha: Any
    """[M, 3] angular acceleration of C, C coordinates (rad/s^2)."""
    gravity: Any
    """[d] gravity, world (m/s^2)."""


class FrameSample(NamedTuple):
    """The motion at one time (fields as in ``ContainerMotion`` without the sample axis)."""

    rot: Any
    pos: Any
    vel: Any
    acc: Any
    omega: Any
    alpha: Any


def sample(m: ContainerMotion, t) -> FrameSample:
    """Linear interpolation at time t (held constant after the last sample)."""
    n = m.pos.shape[0]
    s = jnp.clip(t / m.dt, 0.0, n - 1.0)
    i = jnp.clip(jnp.floor(s).astype(jnp.int32), 0, max(n - 2, 0))
    w = s - i
    j = jnp.minimum(i + 1, n - 1)

    def lerp(a):
        return (1.0 - w) * a[i] + w * a[j]

    return FrameSample(lerp(m.rot), lerp(m.pos), lerp(m.vel), lerp(m.acc), lerp(m.omega), lerp(m.alpha))


def body_force(f: FrameSample, gravity):
    """[d] specific force b = rot^T (g - acc) in C (what an accelerometer in C reads, negated)."""
    return f.rot.T @ (gravity - f.acc)


def at_rest(dim: int = 3, gravity=None, acc=None, dtype=jnp.float32) -> ContainerMotion:
    """A container at rest in the world (or with a constant acceleration ``acc`` [d])."""
    g = np.zeros(dim)
    g[-1] = -9.81
    g = g if gravity is None else np.asarray(gravity, float)
    a = np.zeros(dim) if acc is None else np.asarray(acc, float)
    f = lambda x: jnp.asarray(x, dtype)
    z = np.zeros((2, dim))
    return ContainerMotion(f(1.0), f(np.stack([np.eye(dim)] * 2)), f(z), f(z), f(np.stack([a, a])),
                           f(np.zeros((2, 3))), f(np.zeros((2, 3))), f(g))


def from_arrays(dt, rot, pos, vel, acc, omega, alpha, gravity, dtype=jnp.float32) -> ContainerMotion:
    """A ``ContainerMotion`` from host arrays (cast to the SPH dtype)."""
    f = lambda x: jnp.asarray(np.asarray(x, float), dtype)
    return ContainerMotion(f(dt), f(rot), f(pos), f(vel), f(acc), f(omega), f(alpha), f(gravity))


def with_vibration(m: ContainerMotion, freq: float, amp: float, t_end: float) -> ContainerMotion:
    """Superpose a harmonic tray vibration on every world axis while t <= t_end (the paper's
    5 Hz, 2 m/s^2): acc += amp sin(w t), consistent vel += -amp/w cos(w t) and
    pos += -amp/w^2 sin(w t) (zero-mean displacement, no drift)."""
    if freq <= 0 or amp < 0:
        raise ValueError(f"vibration = ({freq} Hz, {amp} m/s^2) is invalid: frequency > 0, amplitude >= 0")
    n, d = m.pos.shape
    t = jnp.arange(n, dtype=m.pos.dtype) * m.dt
    w = 2.0 * np.pi * freq
    on = (t <= t_end).astype(m.pos.dtype)[:, None]
    one = jnp.ones((1, d), m.pos.dtype)
    sa = (amp * jnp.sin(w * t))[:, None] * one * on
    sv = (-amp / w * jnp.cos(w * t))[:, None] * one * on
    sp = (-amp / w**2 * jnp.sin(w * t))[:, None] * one * on
    return ContainerMotion(m.dt, m.rot, m.pos + sp, m.vel + sv, m.acc + sa, m.omega, m.alpha, m.gravity)
