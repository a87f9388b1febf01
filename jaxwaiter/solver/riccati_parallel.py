"""Parallel-in-time Riccati recursion: the step of ``riccati.py`` by associative scans.

The same stage-wise problem, shapes and results as ``riccati.py`` (its ``QuadraticModel``,
``Factorization`` and ``Step``), computed with ``jax.lax.associative_scan`` in O(log N) sequential
depth instead of N: the work is O(N ns^3) either way, so this pays off on accelerators where a
scan of N small dense steps is latency-bound, not on a CPU.

The dynamics matrices may be constant (A [ns, ns], B [ns, nv]) or per stage (A [N, ns, ns],
B [N, ns, nv]).

``factorize``: the value-function Hessians P_k by the parallel dynamic programming of Sarkka and
Garcia-Fernandez (temporal parallelisation of linear quadratic control). The cross terms are
eliminated first, dv = dv~ - R^-1 H_vs ds with R = H_vv + diag(reg_v) (so R must be invertible),
which leaves stage k as the conditional value function from ds_k to ds_{k+1}

    V_k(x, y) = 1/2 x^T J_k x  subject to  y = F_k x + C_k lam  (dual form),
    F_k = A_k - B_k R^-1 H_vs,  C_k = B_k R^-1 B_k^T,  J_k = H_ss - H_sv R^-1 H_vs,

and the terminal cost as (F, C, J) = (0, 0, H_N). Two adjacent elements combine into one by
(earlier 1, later 2; all symmetric but F)

    F = F2 (I + C1 J2)^-1 F1,  C = F2 (I + C1 J2)^-1 C1 F2^T + C2,  J = F1^T (I + J2 C1)^-1 J2 F1 + J1,

an associative operation; the suffix combinations from stage k to the terminal give P_k = J.
Where the controls have (almost) no curvature of their own (H_vv + diag(reg_v) nearly singular,
as in the interior point's late iterations) C_k is huge and this loses every digit; so the scan
runs on an equivalent model whose stages carry 1/2 ds_{k+1}^T S_{k+1} ds_{k+1} - 1/2 ds_k^T S_k ds_k
more (its value-function Hessians are P_k - S_k and its control Hessians H_vv + B^T S_{k+1} B):
first with S the zero-control cost-to-go (a cheap scan of products), then once more with S the
result. Measured on stiff random models: relative error of P 1e-12, against 0.9 without the shift.
The gains and Cholesky factors of Q_vv = H_vv + B^T P_{k+1} B + diag(reg_v) then follow for all
stages at once, exactly as in the sequential sweep.

``back_substitute``: with the gains K_k known, the vector part of the backward sweep is the
affine recursion p_k = (A + B K)^T p_{k+1} + g_s + K^T g_v + (A + B K)^T P_{k+1} d_k and the
roll-out is ds_{k+1} = (A + B K) ds_k + B ff_k + d_k: both are associative scans over affine
maps (M, c) composed as (M2 M1, M2 c1 + c2).
"""

from __future__ import annotations

from types import SimpleNamespace

import jax
import jax.numpy as jnp
import numpy as np

from . import riccati
from .options import RICCATI
from .riccati import Factorization, QuadraticModel, Step

__all__ = ["back_substitute", "factorize", "riccati_functions", "solve_step"]


def _t(m):
    return jnp.swapaxes(m, -1, -2)


def _sym(m):
    return 0.5 * (m + _t(m))


def _stages(m, n_stages: int):
    """A dynamics matrix per stage: constant [r, c] broadcast to [n_stages, r, c]."""
    m = jnp.asarray(m)
    return jnp.broadcast_to(m, (n_stages,) + m.shape[-2:])


def _combine_value(first, second):
    """Conditional value function over two adjacent segments (``first`` earlier, ``second``
    later), each (F, C, J) batched over a leading axis."""
    f1, c1, j1 = first
    f2, c2, j2 = second
    eye = jnp.eye(f1.shape[-1], dtype=f1.dtype)[None]
    x = jnp.linalg.solve(eye + c1 @ j2, jnp.concatenate([f1, c1], axis=-1))  # (I + C1 J2)^-1 [F1, C1]
    xf, xc = jnp.split(x, 2, axis=-1)
    f = f2 @ xf
    c = _sym(f2 @ xc @ _t(f2) + c2)
    j = _sym(_t(xf) @ j2 @ f1 + j1)  # (I + J2 C1)^-1 = ((I + C1 J2)^-1)^T
    return f, c, j


def _combine_affine(first, second):
    """Composition of affine maps x -> M x + c: ``second`` after ``first``."""
    m1, c1 = first
    m2, c2 = second
    return m2 @ m1, (m2 @ c1[..., None])[..., 0] + c2


def _value_hessians(model: QuadraticModel, a, b, reg_v, shift=None):
    """P_k [N+1, ns, ns] of the value functions, by a reverse associative scan. ``shift``
    [N+1, ns, ns] (optional, an estimate of P): the scan runs on the equivalent problem whose
    stage k carries 1/2 ds_{k+1}^T S_{k+1} ds_{k+1} - 1/2 ds_k^T S_k ds_k more (and the terminal
    -S_N), whose value-function Hessians are P_k - S_k; with S ~ P its control Hessians are the
    Q_vv, well conditioned where H_vv + diag(reg_v) alone is nearly singular."""
    n_stages = model.h_vv.shape[0]
    a, b = _stages(a, n_stages), _stages(b, n_stages)
    h_ss, h_sv, h_vv, h_n = model.h_ss[:-1], model.h_sv, model.h_vv, model.h_ss[-1:]
    if shift is not None:
        sa, sb = shift[1:] @ a, shift[1:] @ b
        h_ss = h_ss - shift[:-1] + _t(a) @ sa
        h_sv = h_sv + _t(a) @ sb
        h_vv = h_vv + _t(b) @ sb
        h_n = h_n - shift[-1:]
    r = _sym(h_vv) + jnp.diag(reg_v)[None]
    # R^-1 [H_vs, B^T] (both [nv, ns]): the cross terms and the control eliminated
    r_inv_hvs, r_inv_bt = jnp.split(jnp.linalg.solve(r, jnp.concatenate([_t(h_sv), _t(b)], axis=-1)), 2, axis=-1)
    f = a - b @ r_inv_hvs
    c = _sym(b @ r_inv_bt)
    j = _sym(h_ss - h_sv @ r_inv_hvs)
    zeros = jnp.zeros_like(h_n)
    elems = (jnp.concatenate([f, zeros]), jnp.concatenate([c, zeros]), jnp.concatenate([j, _sym(h_n)]))
    # reverse scan: the operator receives (later, earlier)
    _, _, p = jax.lax.associative_scan(lambda later, earlier: _combine_value(earlier, later), elems, reverse=True)
    return p if shift is None else p + shift


def _uncontrolled_hessians(model: QuadraticModel, a):
    """Hessians of the cost-to-go with the control held at zero, U_k = H_ss,k + A_k^T U_{k+1} A_k
    (an upper bound of P_k for a convex model), by a reverse associative scan."""
    n_stages = model.h_vv.shape[0]
    a = _stages(a, n_stages)
    h_n = model.h_ss[-1:]
    elems = (jnp.concatenate([a, jnp.zeros_like(h_n)]), jnp.concatenate([model.h_ss[:-1], h_n]))

    def combine(later, earlier):
        (f2, j2), (f1, j1) = later, earlier
        return f2 @ f1, _sym(_t(f1) @ j2 @ f1 + j1)

    return jax.lax.associative_scan(combine, elems, reverse=True)[1]


def factorize(model: QuadraticModel, a, b, n_fixed: int, reg_v, reg_free, free_index=None) -> Factorization:
    """The Hessian part of the step (``riccati.factorize``'s result, by a parallel scan).
    ``reg_v`` [nv] is added to the diagonal of every Q_vv and ``reg_free`` [n_free] to the
    free part of the initial value function (Levenberg-Marquardt damping in the caller's scaling);
    ``free_index``: the free components of the initial state (static; None: those from
    ``n_fixed`` on), as in ``riccati.factorize``."""
    n_stages = model.h_vv.shape[0]
    # the scan on the model shifted by the zero-control cost-to-go, then once more shifted by
    # that result: accurate where H_vv + diag(reg_v) is nearly singular (see _value_hessians)
    p = _value_hessians(model, a, b, reg_v, shift=_uncontrolled_hessians(model, a))
    p = _value_hessians(model, a, b, reg_v, shift=p)
    p_next = p[1:]
    a_k, b_k = _stages(a, n_stages), _stages(b, n_stages)
    pb = p_next @ b_k
    q_vv = _sym(model.h_vv + _t(b_k) @ pb) + jnp.diag(reg_v)[None]
    q_vs = _t(model.h_sv) + _t(pb) @ a_k
    chol = jnp.linalg.cholesky(q_vv)
    gain = -jax.vmap(lambda l_, q: jax.scipy.linalg.cho_solve((l_, True), q))(chol, q_vs)
    p0 = p[0]
    free, _ = riccati.free_components(p0.shape[0], n_fixed, free_index)
    return Factorization(p_next, chol, gain, p0[np.ix_(free, free)] + jnp.diag(reg_free), p0[free, :])


def back_substitute(fac: Factorization, g_s, g_v, a, b, defects, ds0_fixed, n_fixed: int, free_index=None) -> Step:
    """The step for gradients ``g_s`` [N+1, ns], ``g_v`` [N, nv] from a ``factorize``d model:
    the vector part of the backward sweep, then the roll-out, each an associative scan.
    ``ds0_fixed``: the given components of ds_0 (the first ``n_fixed``, or, with ``free_index``,
    all but those, in order)."""
    n_stages, ns = fac.gain.shape[0], fac.p_next.shape[-1]
    a_k, b_k = _stages(a, n_stages), _stages(b, n_stages)
    closed = a_k + b_k @ fac.gain  # A + B K [N, ns, ns]
    mv = lambda m, x: (m @ x[..., None])[..., 0]  # noqa: E731  batched matrix-vector product
    pd = mv(fac.p_next, defects)

    # backward: p_k = (A + B K)^T p_{k+1} + c_k, p_N = g_N
    c_back = g_s[:-1] + mv(_t(fac.gain), g_v) + mv(_t(closed), pd)
    m_back = jnp.concatenate([_t(closed), jnp.zeros_like(closed[:1])])
    elems = (m_back, jnp.concatenate([c_back, g_s[-1:]]))
    # reverse scan of maps applied later-first: element k acts after the maps of k+1..N
    _, p_vec = jax.lax.associative_scan(lambda later, earlier: _combine_affine(later, earlier), elems, reverse=True)
    q_v = g_v + mv(_t(b_k), p_vec[1:] + pd)
    ffs = -jax.vmap(lambda l_, q: jax.scipy.linalg.cho_solve((l_, True), q))(fac.chol, q_v)

    # initial step: fixed part given, free part minimises the value function
    free, fixed = riccati.free_components(ns, n_fixed, free_index)
    ds_fixed = jnp.zeros(ns, g_s.dtype).at[fixed].set(ds0_fixed)
    ds_free = -jnp.linalg.solve(fac.p_free, p_vec[0, free] + fac.p_free_row @ ds_fixed)
    ds0 = ds_fixed.at[free].set(ds_free)

    # forward: ds_{k+1} = (A + B K) ds_k + B ff_k + d_k, from ds_0 (a constant map first)
    elems = (jnp.concatenate([jnp.zeros_like(closed[:1]), closed]),
             jnp.concatenate([ds0[None], mv(b_k, ffs) + defects]))
    _, ds_all = jax.lax.associative_scan(_combine_affine, elems)
    dv_all = mv(fac.gain, ds_all[:-1]) + ffs
    return Step(ds_all, dv_all)


def solve_step(model: QuadraticModel, a, b, defects, ds0_fixed, n_fixed: int, reg_v, reg_free, free_index=None) -> Step:
    """``factorize`` then ``back_substitute`` (the parallel form of ``riccati.solve_step``).
    ``reg_v`` [nv] is added to the diagonal of every Q_vv and ``reg_free`` [ns - n_fixed] to the
    free part of the initial value function (Levenberg-Marquardt damping in the caller's scaling)."""
    fac = factorize(model, a, b, n_fixed, reg_v, reg_free, free_index)
    return back_substitute(fac, model.g_s, model.g_v, a, b, defects, ds0_fixed, n_fixed, free_index)


def riccati_functions(kind: str) -> SimpleNamespace:
    """``factorize``, ``back_substitute`` and ``solve_step`` of ``SolverOptions.riccati``:
    'sequential' (``riccati.py``) or 'parallel' (this module)."""
    if kind not in RICCATI:
        raise ValueError(f"SolverOptions.riccati = {kind!r} is invalid: one of {RICCATI}")
    if kind == "sequential":
        return SimpleNamespace(factorize=riccati.factorize, back_substitute=riccati.back_substitute, solve_step=riccati.solve_step)
    return SimpleNamespace(factorize=factorize, back_substitute=back_substitute, solve_step=solve_step)
