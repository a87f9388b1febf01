"""Derivatives of node rows that read the inverse dynamics' outputs, from their structure.

Notation (one node):

  s [ns]        the node state; its joint part x = s[:3n + 1] = (q, q', q'', t_e)
  p(x) [3n]     the joint motion (q, qd, qdd) = (q, q' / t_e, q'' / t_e^2) (``problem.physical``)
  Y(p) [ny]     outputs of the inverse dynamics (torques, cup wrenches): affine in qdd
  u [nd + ny]   (s[direct], Y(p(x))): the rows' inputs, ``direct`` a fixed selection of s
  g(s) = r(u)   the rows [m], r cheap (limits, contact margins, slosh rows)
  z [m]         the duals weighting the Hessian

With T = du/ds = [E_direct; J_Y P] (P = dp/ds, J_Y = dY/dp), ybar = dr/dY^T z and
g_p = J_Y^T ybar, the chain rule gives

    grad^2 (z^T g) = T^T H_r T + P^T H_Y P + grad^2_s (g_p^T p(x)),

H_r the Hessian of z^T r in u (cheap: forward over reverse through r alone) and H_Y that of
ybar^T Y in p (``newton_euler.weighted_hessian``, the costly part: differences of the exact
gradient along q and qd). Y is differentiated forward once (3n tangents) where autodiff of g
would take ns forward-over-reverse tangents through the Newton-Euler pass. ``first_order`` gives
everything but P^T H_Y P, so that a caller can add it at some nodes only.
"""

from __future__ import annotations

from typing import Any, Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ..problem import physical
from ..dynamics.newton_euler import weighted_hessian


def value_jacobian_hessian(cfun: Callable, x, z, exact: bool = True):
    """(c(x), dc/dx, the Hessian of z^T c (zeros unless ``exact``)) from one forward-over-reverse
    pass (symmetrised)."""
    if not exact:
        return cfun(x), jax.jacfwd(cfun)(x), jnp.zeros((x.shape[0], x.shape[0]), x.dtype)

    def f(y):
        c, pull = jax.vjp(cfun, y)
        out = (c, pull(z)[0])
        return out, out

    (jac, hz), (c, _) = jax.jacfwd(f, has_aux=True)(x)
    return c, jac, 0.5 * (hz + hz.T)


def joint_motion(x, n: int):
    """[3n] p = (q, qd, qdd) (rad, rad/s, rad/s^2) of a node state's joint part x [3n + 1]."""
    ph = physical(x, n)
    return jnp.concatenate([ph.q, ph.qd, ph.qdd])


class FirstOrder(NamedTuple):
    """The rows' value and derivatives without the outputs' curvature P^T H_Y P."""

    c: Any
    """[m] the rows."""
    j: Any
    """[m, ns] their Jacobian in s."""
    h: Any
    """[ns, ns] the Hessian of z^T g without P^T H_Y P."""
    p: Any
    """[3n] the joint motion p(x)."""
    ybar: Any
    """[ny] the outputs' weights dr/dY^T z."""
    pmat: Any
    """[3n, ns] P = dp/ds."""


def first_order(rows: Callable, y_fun: Callable, s, z, direct, n: int) -> FirstOrder:
    """``FirstOrder`` of g(s) = rows(u), u = (s[direct], y_fun(p(x))) (module doc); ``direct``
    a static index array into s."""
    ns, nx = s.shape[0], 3 * n + 1
    direct = np.asarray(direct, dtype=int)
    x = s[:nx]
    p = joint_motion(x, n)
    y, y_lin = jax.linearize(y_fun, p)
    j_y = jax.vmap(y_lin, out_axes=1)(jnp.eye(3 * n, dtype=s.dtype))  # [ny, 3n], forward mode only
    u = jnp.concatenate([s[direct], y])
    c, j_u, h_u = value_jacobian_hessian(rows, u, z)
    nd = direct.shape[0]
    ybar = j_u[:, nd:].T @ z
    g_p = j_y.T @ ybar
    pmat = jnp.pad(jax.jacfwd(lambda xx: joint_motion(xx, n))(x), ((0, 0), (0, ns - nx)))
    select = jnp.asarray(np.eye(ns)[direct], s.dtype)
    tmat = jnp.concatenate([select, j_y @ pmat], axis=0)
    h_p = jax.hessian(lambda xx: jnp.dot(g_p, joint_motion(xx, n)))(x)
    h = (tmat.T @ h_u @ tmat).at[:nx, :nx].add(h_p)
    return FirstOrder(c, j_u @ tmat, h, p, ybar, pmat)


def output_curvature(y_fun: Callable, d: FirstOrder, n: int):
    """[ns, ns] P^T H_Y P: the curvature of the outputs the rows read, weighted by ybar."""
    return d.pmat.T @ weighted_hessian(y_fun, d.p, d.ybar, n) @ d.pmat


def derivatives(rows: Callable, y_fun: Callable, s, z, direct, n: int):
    """(g, dg/ds, Hessian of z^T g) of g(s) = rows(s[direct], y_fun(p(x))) (module doc)."""
    d = first_order(rows, y_fun, s, z, direct, n)
    h = d.h + output_curvature(y_fun, d, n)
    return d.c, d.j, 0.5 * (h + h.T)


__all__ = ["FirstOrder", "derivatives", "first_order", "joint_motion", "output_curvature", "value_jacobian_hessian"]
