"""Riccati recursion for the Gauss-Newton step of a stage-wise problem with linear dynamics.

Minimise sum_k (1/2 [ds;dv]^T H_k [ds;dv] + g_k^T [ds;dv]) + 1/2 ds_N^T H_N ds_N + g_N^T ds_N
subject to ds_{k+1} = A ds_k + B dv_k + d_k (d_k: the shooting defects), with the first
``n_fixed`` components of ds_0 given (the known start state) and the rest free (t_e).
Shapes: H_ss [N+1, ns, ns], H_sv [N, ns, nv], H_vv [N, nv, nv], g_s [N+1, ns], g_v [N, nv].
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp


class QuadraticModel(NamedTuple):
    """Stage-wise quadratic model of the merit function (see module doc for shapes)."""

    h_ss: Any
    h_sv: Any
    h_vv: Any
    g_s: Any
    g_v: Any


class Step(NamedTuple):
    """Newton step: ``ds`` [N+1, ns], ``dv`` [N, nv]."""

    ds: Any
    dv: Any


def solve_step(model: QuadraticModel, a, b, defects, ds0_fixed, n_fixed: int, reg_v, reg_free) -> Step:
    """Backward Riccati sweep, then forward roll-out of the step. ``reg_v`` [nv] is added to
    the diagonal of every Q_vv and ``reg_free`` [ns - n_fixed] to the free part of the initial
    value function (Levenberg-Marquardt damping in the caller's scaling)."""
    ns = a.shape[0]

    def backward(carry, xs):
        p_mat, p_vec = carry
        h_ss, h_sv, h_vv, g_s, g_v, d = xs
        pd = p_vec + p_mat @ d
        q_ss = h_ss + a.T @ p_mat @ a
        q_vs = h_sv.T + b.T @ p_mat @ a
        q_vv = h_vv + b.T @ p_mat @ b
        q_vv = q_vv + jnp.diag(reg_v)
        q_s = g_s + a.T @ pd
        q_v = g_v + b.T @ pd
        chol = jax.scipy.linalg.cho_factor(q_vv)
        gain = -jax.scipy.linalg.cho_solve(chol, q_vs)
        ff = -jax.scipy.linalg.cho_solve(chol, q_v)
        p_new = q_ss + q_vs.T @ gain
        p_new = 0.5 * (p_new + p_new.T)
        p_vec_new = q_s + q_vs.T @ ff
        return (p_new, p_vec_new), (gain, ff)

    xs = (model.h_ss[:-1], model.h_sv, model.h_vv, model.g_s[:-1], model.g_v, defects)
    (p0, p0_vec), (gains, ffs) = jax.lax.scan(backward, (model.h_ss[-1], model.g_s[-1]), xs, reverse=True)

    # initial step: fixed part given, free part minimises the value function
    free = jnp.arange(ns) >= n_fixed
    ds_fixed = jnp.where(free, 0.0, jnp.pad(ds0_fixed, (0, ns - n_fixed)))
    p_ff = p0[n_fixed:, n_fixed:]
    p_ff = p_ff + jnp.diag(reg_free)
    rhs = p0_vec[n_fixed:] + p0[n_fixed:, :] @ ds_fixed
    ds_free = -jnp.linalg.solve(p_ff, rhs)
    ds0 = ds_fixed + jnp.pad(ds_free, (n_fixed, 0))

    def forward(ds, xs):
        gain, ff, d = xs
        dv = gain @ ds + ff
        return a @ ds + b @ dv + d, (ds, dv)

    ds_last, (ds_all, dv_all) = jax.lax.scan(forward, ds0, (gains, ffs, defects))
    return Step(jnp.concatenate([ds_all, ds_last[None]], axis=0), dv_all)
