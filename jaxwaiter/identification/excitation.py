"""Exciting trajectories: finite Fourier series per joint, rest-to-rest, optimised (optax) to
minimise the condition number of the stacked base regressor within the joint limits.

Notation: n joints, L harmonics, S samples over one period T_f, omega_f = 2 pi / T_f.

    q_j(t)   = q0_j + sum_l ( a_jl / (omega_f l) sin(omega_f l t) - b_jl / (omega_f l) cos(omega_f l t) )
    qd_j(t)  = sum_l ( a_jl cos(omega_f l t) + b_jl sin(omega_f l t) )
    qdd_j(t) = sum_l omega_f l ( -a_jl sin(omega_f l t) + b_jl cos(omega_f l t) )

Rest-to-rest: sum_l a_jl = 0 (qd = 0) and sum_l l b_jl = 0 (qdd = 0) at t = 0 and, by
periodicity, at t = T_f; the coefficients are kept on these planes exactly by a null-space
parametrisation, so any optimiser step keeps them. The trajectory starts and ends at the
same position q(0) = q(T_f) at rest (it can be repeated).

Objective: log cond(W_b), W_b [S n, r] the base regressor stacked over the S samples, plus a
quadratic penalty on the use of each limit (position about the range centre, speed,
acceleration, jerk, nominal-model torque) beyond ``margin``. The result is then scaled down
(amplitudes only) until every limit holds on a grid ``check_factor`` times finer.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import optax

from .._pytree import pytree_dataclass, static_field
from ..dynamics.inverse_dynamics import inverse_dynamics
from ..errors import field_error
from ..model.robot import Robot
from .base import BaseParameters
from .regressor import map_states, regressor, stacked_regressor


@pytree_dataclass
class FourierTrajectory:
    """A rest-to-rest finite Fourier series per joint (see the module docstring)."""

    a: Any
    """[n, L] cosine coefficients of qd (rad/s)."""
    b: Any
    """[n, L] sine coefficients of qd (rad/s)."""
    q0: Any
    """[n] offset of q (rad)."""
    period: float = static_field(default=10.0)
    """T_f, the period and duration (s)."""

    @property
    def omega(self) -> float:
        """Fundamental angular frequency omega_f = 2 pi / T_f (rad/s)."""
        return 2.0 * np.pi / self.period

    def sample(self, t):
        """q, qd, qdd, qddd [S, n] at times t [S] (s)."""
        t = jnp.asarray(t, float)
        L = self.a.shape[1]
        wl = self.omega * jnp.arange(1, L + 1, dtype=float)[None, :]  # [1, L]
        ph = t[:, None] * wl  # [S, L]
        s, c = jnp.sin(ph), jnp.cos(ph)
        q = self.q0[None, :] + s @ (self.a / wl).T - c @ (self.b / wl).T
        qd = c @ self.a.T + s @ self.b.T
        qdd = -s @ (self.a * wl).T + c @ (self.b * wl).T
        qddd = -c @ (self.a * wl**2).T - s @ (self.b * wl**2).T
        return q, qd, qdd, qddd

    def times(self, n_samples: int):
        """n_samples equally spaced times over [0, T_f) (s)."""
        return jnp.arange(n_samples) * (self.period / n_samples)


@pytree_dataclass
class ExcitationResult:
    """An optimised exciting trajectory and its diagnostics."""

    trajectory: FourierTrajectory
    """The trajectory (rest-to-rest, within the limits)."""
    cond_initial: float = static_field(default=np.nan)
    """cond(W_b) of the initial (random, feasible) trajectory."""
    cond_final: float = static_field(default=np.nan)
    """cond(W_b) of the returned trajectory."""
    limit_use: dict = static_field(default=None, compare=False, hash=False)
    """Largest |value| / limit over the fine check grid, per limit kind (<= 1 holds)."""
    scale: float = static_field(default=1.0)
    """Amplitude factor applied after the optimisation to meet the limits (1: none needed)."""
    steps: int = static_field(default=0)
    """Optimiser steps taken."""


def _null_basis(v: np.ndarray) -> np.ndarray:
    """[L, L-1] orthonormal basis of the plane v . x = 0."""
    _, _, vt = np.linalg.svd(v[None, :])
    return vt[1:].T


def _limits(robot: Robot):
    lim = robot.limits()
    lo, hi = lim["q_min"], lim["q_max"]
    fin = np.isfinite(lo) & np.isfinite(hi)
    centre = np.where(fin, 0.5 * (lo + hi), 0.0)
    half = np.where(fin, 0.5 * (hi - lo), np.inf)
    return centre, half, lim


def limit_use(robot: Robot, traj: FourierTrajectory, n_samples: int) -> dict[str, float]:
    """Largest |value| / limit on ``n_samples`` times of one period, per limit (<= 1 holds):
    position (about the range centre, against the half range), speed, acceleration, jerk,
    torque of the robot's nominal model."""
    centre, half, lim = _limits(robot)
    q, qd, qdd, qddd = (np.asarray(x) for x in traj.sample(traj.times(n_samples)))
    tau = map_states(_tau, robot, q, qd, qdd)
    with np.errstate(divide="ignore", invalid="ignore"):
        return {
            "q": float(np.max(np.abs(q - centre) / half)),
            "qd": float(np.max(np.abs(qd) / lim["qd_max"])),
            "qdd": float(np.max(np.abs(qdd) / lim["qdd_max"])),
            "qddd": float(np.max(np.abs(qddd) / lim["qddd_max"])),
            "tau": float(np.max(np.abs(tau) / lim["tau_max"])),
        }


@jax.jit
def _tau(robot, q, qd, qdd):
    return jax.vmap(inverse_dynamics, in_axes=(None, 0, 0, 0))(robot, q, qd, qdd)


def _base_regressor(robot, independent, q, qd, qdd):
    W = jax.vmap(regressor, in_axes=(None, 0, 0, 0))(robot, q, qd, qdd)  # [S, n, P]
    return W[:, :, jnp.asarray(independent)].reshape(-1, len(independent))


def base_condition(robot: Robot, base: BaseParameters, traj: FourierTrajectory, n_samples: int) -> float:
    """cond(W_b) of the base regressor stacked over ``n_samples`` times of one period."""
    q, qd, qdd, _ = traj.sample(traj.times(n_samples))
    Wb = base.base_regressor(stacked_regressor(robot, q, qd, qdd))
    return float(np.linalg.cond(Wb.reshape(-1, base.n_base)))


def _make_loss(robot, base, period, L, n_samples, margin, weight):
    na = jnp.asarray(_null_basis(np.ones(L)))
    nb = jnp.asarray(_null_basis(np.arange(1, L + 1, dtype=float)))
    centre, half, lim = _limits(robot)
    inv = {k: jnp.asarray(np.where(np.isfinite(v), 1.0 / v, 0.0)) for k, v in lim.items()}
    inv_half = jnp.asarray(np.where(np.isfinite(half), 1.0 / half, 0.0))
    centre = jnp.asarray(centre)
    ind = base.independent
    t = jnp.arange(n_samples) * (period / n_samples)

    def unpack(z):
        za, zb, q0 = z["a"], z["b"], z["q0"]
        return FourierTrajectory(a=za @ na.T, b=zb @ nb.T, q0=q0, period=period)

    def loss(z):
        tr = unpack(z)
        q, qd, qdd, qddd = tr.sample(t)
        sv = jnp.linalg.svd(_base_regressor(robot, ind, q, qd, qdd), compute_uv=False)
        tau = jax.vmap(inverse_dynamics, in_axes=(None, 0, 0, 0))(robot, q, qd, qdd)
        uses = [
            jnp.abs(q - centre[None]) * inv_half[None],
            jnp.abs(qd) * inv["qd_max"][None],
            jnp.abs(qdd) * inv["qdd_max"][None],
            jnp.abs(qddd) * inv["qddd_max"][None],
            jnp.abs(tau) * inv["tau_max"][None],
        ]
        pen = sum(jnp.sum(jax.nn.relu(u - margin) ** 2) for u in uses) / n_samples
        return jnp.log(sv[0] / sv[-1]) + weight * pen

    return loss, unpack, na, nb


def optimise_excitation(
    robot: Robot,
    base: BaseParameters,
    *,
    harmonics: int = 5,
    period: float = 10.0,
    n_samples: int = 100,
    steps: int = 200,
    learning_rate: float = 0.02,
    margin: float = 0.9,
    weight: float = 100.0,
    check_factor: int = 10,
    seed: int = 0,
    q_center=None,
) -> ExcitationResult:
    """Optimise a rest-to-rest Fourier trajectory for a small cond(W_b) within the limits.

    Args:
      harmonics: L, harmonics per joint (>= 3: two are used by the rest-to-rest conditions).
      period: T_f (s), the trajectory's duration.
      n_samples: S, times per period in the objective.
      steps: optax Adam steps (0: return the random initial trajectory, scaled into the limits).
      margin: penalised use of each limit (fraction).
      check_factor: the limits are verified on check_factor * n_samples times.
      q_center: [n] initial offset q0 (default: the centre of each joint's range).
    """
    if harmonics < 3:
        raise field_error("harmonics", harmonics, "an integer >= 3 (two harmonics go to the rest-to-rest conditions)")
    if not period > 0:
        raise field_error("period", period, "a duration > 0 s")
    n, L = robot.n_joints, harmonics
    centre, _, lim = _limits(robot)
    q0 = centre if q_center is None else np.asarray(q_center, float)
    if q0.shape != (n,):
        raise field_error("q_center", q_center, f"an array of shape ({n},), one per joint")
    loss, unpack, _, _ = _make_loss(robot, base, float(period), L, n_samples, margin, weight)
    rng = np.random.default_rng(seed)
    vmax = np.where(np.isfinite(lim["qd_max"]), lim["qd_max"], 2.0)
    amp = 0.3 * vmax[:, None] / L
    z = {
        "a": jnp.asarray(rng.normal(size=(n, L - 1)) * amp),
        "b": jnp.asarray(rng.normal(size=(n, L - 1)) * amp),
        "q0": jnp.asarray(q0),
    }
    fine = check_factor * n_samples
    z = _scale_into_limits(robot, unpack, z, fine)[0]
    cond0 = base_condition(robot, base, unpack(z), n_samples)
    if steps > 0:
        opt = optax.adam(learning_rate)
        state = opt.init(z)

        @jax.jit
        def step(z, state):
            val, g = jax.value_and_grad(loss)(z)
            upd, state = opt.update(g, state, z)
            return optax.apply_updates(z, upd), state, val

        best, best_val = z, np.inf
        for _ in range(steps):
            z_new, state, val = step(z, state)
            if np.isfinite(float(val)) and float(val) < best_val:
                best, best_val = z, float(val)
            z = z_new
        z = best
    z, scale = _scale_into_limits(robot, unpack, z, fine)
    tr = unpack(z)
    tr = FourierTrajectory(a=np.asarray(tr.a), b=np.asarray(tr.b), q0=np.asarray(tr.q0), period=float(period))
    return ExcitationResult(
        trajectory=tr,
        cond_initial=cond0,
        cond_final=base_condition(robot, base, tr, n_samples),
        limit_use=limit_use(robot, tr, fine),
        scale=scale,
        steps=steps,
    )


def _scale_into_limits(robot, unpack, z, n_check, safety: float = 0.98):
    """Scale the amplitudes down (bisection) until every limit use is <= safety."""

    def worst(s):
        zz = {"a": z["a"] * s, "b": z["b"] * s, "q0": z["q0"]}
        return max(limit_use(robot, unpack(zz), n_check).values()), zz

    w, zz = worst(1.0)
    if w <= safety:
        return zz, 1.0
    lo, hi = 0.0, 1.0
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        if worst(mid)[0] <= safety:
            lo = mid
        else:
            hi = mid
    if lo == 0.0:
        raise field_error("excitation", "offset q0", "a centre position where the nominal torques at rest are within tau_max")
    return worst(lo)[1], lo
