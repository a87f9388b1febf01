"""Riccati recursion for the Newton step of a stage-wise problem with linearised dynamics.

Minimise sum_k (1/2 [ds;dv]^T H_k [ds;dv] + g_k^T [ds;dv]) + 1/2 ds_N^T H_N ds_N + g_N^T ds_N
subject to ds_{k+1} = A_k ds_k + B_k dv_k + d_k (d_k: the shooting defects), with the first
``n_fixed`` components of ds_0 given (the known start state) and the rest free (t_e), or, with
``free_index``, exactly those components free and all others given.
Shapes: H_ss [N+1, ns, ns], H_sv [N, ns, nv], H_vv [N, nv, nv], g_s [N+1, ns], g_v [N, nv];
the dynamics either constant, A [ns, ns] and B [ns, nv], or per stage, A [N, ns, ns] and
B [N, ns, nv] (a nonlinear step linearised at every interval).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np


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


class Factorization(NamedTuple):
    """The matrix part of the backward sweep, reusable for another gradient (``back_substitute``):
    ``p_next`` [N, ns, ns] value-function Hessians P_{k+1}, ``chol`` [N, nv, nv] Cholesky
    factors of Q_vv, ``gain`` [N, nv, ns] feedback gains, ``p_free`` [ns - n_fixed, ns - n_fixed]
    (damped) and ``p_free_row`` [ns - n_fixed, ns] of the initial value function P_0."""

    p_next: Any
    chol: Any
    gain: Any
    p_free: Any
    p_free_row: Any


def free_components(ns: int, n_fixed: int, free_index):
    """(free, fixed) static index arrays of the initial state's components."""
    free = np.arange(n_fixed, ns) if free_index is None else np.asarray(free_index, dtype=int)
    return free, np.setdiff1d(np.arange(ns), free)


def _per_stage(a, b):
    """(A [N, ns, ns], B [N, ns, nv]) scanned over, or None for constant matrices."""
    return (a, b) if a.ndim == 3 else None


def _stage_ab(a, b, ab_k):
    """This stage's (A, B): the scanned ones, or the constant pair."""
    return (a, b) if ab_k is None else ab_k


def factorize(model: QuadraticModel, a, b, n_fixed: int, reg_v, reg_free, free_index=None) -> Factorization:
    """Backward Riccati sweep of the Hessians of ``model`` (its gradients are not used).
    ``reg_v`` [nv] is added to the diagonal of every Q_vv and ``reg_free`` [n_free] to the
    free part of the initial value function (Levenberg-Marquardt damping in the caller's scaling).
    ``a``, ``b``: constant or per stage (module doc); ``free_index``: the free components of the
    initial state (static; None: those from ``n_fixed`` on)."""
    ab = _per_stage(a, b)
    a_const, b_const = a, b

    def backward(p_mat, xs):
        h_ss, h_sv, h_vv, ab_k = xs
        a, b = _stage_ab(a_const, b_const, ab_k)
        q_ss = h_ss + a.T @ p_mat @ a
        q_vs = h_sv.T + b.T @ p_mat @ a
        q_vv = h_vv + b.T @ p_mat @ b + jnp.diag(reg_v)
        chol = jnp.linalg.cholesky(q_vv)
        gain = -jax.scipy.linalg.cho_solve((chol, True), q_vs)
        p_new = q_ss + q_vs.T @ gain
        return 0.5 * (p_new + p_new.T), (p_mat, chol, gain)

    xs = (model.h_ss[:-1], model.h_sv, model.h_vv, ab)
    p0, (p_next, chol, gain) = jax.lax.scan(backward, model.h_ss[-1], xs, reverse=True)
    if free_index is None:
        return Factorization(p_next, chol, gain, p0[n_fixed:, n_fixed:] + jnp.diag(reg_free), p0[n_fixed:, :])
    free, _ = free_components(p0.shape[0], n_fixed, free_index)
    return Factorization(p_next, chol, gain, p0[np.ix_(free, free)] + jnp.diag(reg_free), p0[free, :])


def back_substitute(fac: Factorization, g_s, g_v, a, b, defects, ds0_fixed, n_fixed: int, free_index=None) -> Step:
    """The step for gradients ``g_s`` [N+1, ns], ``g_v`` [N, nv] from a ``factorize``d model:
    the vector part of the backward sweep, then the forward roll-out. ``ds0_fixed``: the given
    components of ds_0 (the first ``n_fixed``, or, with ``free_index``, all but those, in order)."""
    ns = a.shape[-1]
    ab = _per_stage(a, b)
    a_const, b_const = a, b

    def backward(p_vec, xs):
        p_mat, chol, gain, gs, gv, d, ab_k = xs
        a, b = _stage_ab(a_const, b_const, ab_k)
        pd = p_vec + p_mat @ d
        q_s = gs + a.T @ pd
        q_v = gv + b.T @ pd
        ff = -jax.scipy.linalg.cho_solve((chol, True), q_v)
        return q_s + gain.T @ q_v, ff

    xs = (fac.p_next, fac.chol, fac.gain, g_s[:-1], g_v, defects, ab)
    p0_vec, ffs = jax.lax.scan(backward, g_s[-1], xs, reverse=True)

    # initial step: fixed part given, free part minimises the value function
    if free_index is None:
        free = jnp.arange(ns) >= n_fixed
        ds_fixed = jnp.where(free, 0.0, jnp.pad(ds0_fixed, (0, ns - n_fixed)))
        rhs = p0_vec[n_fixed:] + fac.p_free_row @ ds_fixed
        ds_free = -jnp.linalg.solve(fac.p_free, rhs)
        ds0 = ds_fixed + jnp.pad(ds_free, (n_fixed, 0))
    else:
        free, fixed = free_components(ns, n_fixed, free_index)
        ds_fixed = jnp.zeros(ns, g_s.dtype).at[fixed].set(ds0_fixed)
        ds_free = -jnp.linalg.solve(fac.p_free, p0_vec[free] + fac.p_free_row @ ds_fixed)
        ds0 = ds_fixed.at[free].set(ds_free)

    def forward(ds, xs):
        gain, ff, d, ab_k = xs
        a, b = _stage_ab(a_const, b_const, ab_k)
        dv = gain @ ds + ff
        return a @ ds + b @ dv + d, (ds, dv)

    ds_last, (ds_all, dv_all) = jax.lax.scan(forward, ds0, (fac.gain, ffs, defects, ab))
    return Step(jnp.concatenate([ds_all, ds_last[None]], axis=0), dv_all)


def solve_step(model: QuadraticModel, a, b, defects, ds0_fixed, n_fixed: int, reg_v, reg_free, free_index=None) -> Step:
    """Backward Riccati sweep, then forward roll-out of the step (``factorize`` then
    ``back_substitute``). ``reg_v`` [nv] is added to the diagonal of every Q_vv and
    ``reg_free`` [ns - n_fixed] to the free part of the initial value function
    (Levenberg-Marquardt damping in the caller's scaling)."""
    fac = factorize(model, a, b, n_fixed, reg_v, reg_free, free_index)
    return back_substitute(fac, model.g_s, model.g_v, a, b, defects, ds0_fixed, n_fixed, free_index)
