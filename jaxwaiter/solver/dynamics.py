"""The stage dynamics of the optimal control problem: how a node state follows from the one
before it and the interval's control.

``Linear()`` is the problem's own exact step of the normalised triple integrator,
s_{k+1} = A s_k + B v_k (``problem.integrator_matrices``), on the state s = (q, q', q'', t_e)
[3n+1]: the default, for which the solvers keep their constant-matrix programs.

``Nonlinear`` is a general differentiable step s_{k+1} = f(s_k, v_k, params) on a state that may
carry extra states after t_e, s = (q, q', q'', t_e, x_extra) [3n+1+n_extra] (say a liquid's
slosh modes or a joint's link-side deflection, driven by the joint motion): the interior point
(``ip.py``) then linearises it per interval (A_k, B_k by forward-mode autodiff), adds its
curvature lambda_{k+1}^T d2f weighted by the costates to the Newton step, and rolls the
controls out through f in its line search. The extra states start at ``start_extra`` (fixed),
may have their own node constraints (<= 0, normalised) and terminal conditions (== 0,
normalised), and t_e keeps its role: constant, free at the start, the objective. The integrator
part of f is the caller's to keep: the problem's constraints read q, q', q'' and t_e from the
first 3n+1 components (``step_of_integrator`` is the exact one, to combine with the extras').
"""

from __future__ import annotations

from typing import Any, Callable

import jax
import jax.numpy as jnp

from .._pytree import pytree_dataclass, static_field
from ..problem import integrator_matrices


@pytree_dataclass
class Linear:
    """The exact normalised triple integrator (the problem's default dynamics, no extra states)."""

    n_extra: int = static_field(default=0)
    """Number of states after t_e: none."""


@pytree_dataclass
class Nonlinear:
    """A general differentiable stage step, with optional extra states after t_e."""

    step: Callable = static_field()
    """f(s [ns], v [nv], params) -> s_next [ns]: the state at the end of an interval (normalised
    time, interval length 1 / N), jit-traceable; its Python identity is part of the compiled
    program's key, so define it once (module level), not per call."""
    params: Any = None
    """Numbers of the step (a pytree of arrays, traced: new values need no recompilation)."""
    n_extra: int = static_field(default=0)
    """Number of extra states after t_e."""
    start_extra: Any = None
    """[n_extra] the extra states' fixed start values (None: zeros)."""
    node_rows: Callable | None = static_field(default=None)
    """g(s [ns], params) -> [m_extra] normalised node constraints of the extra states (<= 0 holds),
    appended to the node rows; None: none."""
    node_derivatives: Callable | None = static_field(default=None)
    """(s [ns], z [m_extra], params) -> (g, dg/ds [m_extra, ns], Hessian of z^T g [ns, ns]): the
    ``node_rows``' value, Jacobian and dual-weighted Hessian from structure the step knows (say
    inverse dynamics affine in the accelerations), equal to their autodiff; the interior point's
    exact Newton step uses it in place of forward-over-reverse autodiff of ``node_rows``; None:
    autodiff."""
    step_jacobian: Callable | None = static_field(default=None)
    """(s [ns], v [nv], params) -> (f(s, v) [ns], its Jacobian [ns, ns + nv] in (s, v)) from
    structure the step knows (say which of its parts are linear), equal to forward-mode autodiff;
    ``jacobians`` uses it in place of autodiff of the whole step; None: autodiff."""
    step_curvature: Callable | None = static_field(default=None)
    """(s [ns], v [nv], costate [ns], params) -> [ns + nv, ns + nv] the Hessian of
    costate^T f(s, v) in (s, v) from structure the step knows (say which of its parts are
    linear, or a matrix held over the interval), equal to its autodiff; ``curvature`` uses it in
    place of forward-over-reverse autodiff of the whole step; None: autodiff."""
    terminal_rows: Callable | None = static_field(default=None)
    """r(s_N [ns], params) -> [r_extra] normalised terminal conditions (== 0), appended to the
    terminal residual; None: none."""
    row_names: tuple = static_field(default=())
    """Names of the ``node_rows`` (for reports; empty: 'extra:i')."""


StageDynamics = Linear | Nonlinear
LINEAR = Linear()


def is_linear(dyn) -> bool:
    """True for the problem's own triple integrator (``None`` or ``Linear``)."""
    return dyn is None or isinstance(dyn, Linear)


def step_of_integrator(s, v, N: int):
    """The exact integrator step of the first 3n+1 components of s (the rest unchanged): the
    joint part of a ``Nonlinear`` step."""
    n = v.shape[-1]
    a, b = integrator_matrices(n, N, dtype=s.dtype)
    head = a @ s[: 3 * n + 1] + b @ v
    return jnp.concatenate([head, s[3 * n + 1 :]])


def start_extra(dyn, dtype=jnp.float64):
    """[n_extra] the extra states' start values."""
    if is_linear(dyn) or dyn.n_extra == 0:
        return jnp.zeros((0,), dtype)
    if dyn.start_extra is None:
        return jnp.zeros((dyn.n_extra,), dtype)
    return jnp.asarray(dyn.start_extra, dtype).reshape(dyn.n_extra)


def rollout(dyn: Nonlinear, s0, v):
    """Node states [N+1, ns] from the start s0 [ns] and the controls v [N, nv] through f."""

    def one(s, vk):
        s1 = dyn.step(s, vk, dyn.params)
        return s1, s1

    _, ss = jax.lax.scan(one, s0, v)
    return jnp.concatenate([s0[None], ss], axis=0)


def defects(dyn: Nonlinear, s, v):
    """[N, ns] shooting defects f(s_k, v_k) - s_{k+1}."""
    return jax.vmap(lambda x, u: dyn.step(x, u, dyn.params))(s[:-1], v) - s[1:]


def jacobians(dyn: Nonlinear, s, v):
    """(A_k [N, ns, ns], B_k [N, ns, nv], defects [N, ns]): the step linearised at every interval
    (``Nonlinear.step_jacobian`` where given, else forward-mode autodiff)."""
    ns = s.shape[1]
    if dyn.step_jacobian is not None:
        f_val, jac = jax.vmap(lambda x, u: dyn.step_jacobian(x, u, dyn.params))(s[:-1], v)
        return jac[:, :, :ns], jac[:, :, ns:], f_val - s[1:]

    def one(x, u):
        xu = jnp.concatenate([x, u])
        f = lambda y: dyn.step(y[:ns], y[ns:], dyn.params)  # noqa: E731
        return f(xu), jax.jacfwd(f)(xu)

    f_val, jac = jax.vmap(one)(s[:-1], v)
    return jac[:, :, :ns], jac[:, :, ns:], f_val - s[1:]


def curvature(dyn: Nonlinear, s, v, costate_next):
    """[N, ns+nv, ns+nv] Hessian of lambda_{k+1}^T f(s_k, v_k) in (s_k, v_k) per interval, for the
    costates ``costate_next`` [N, ns] (``Nonlinear.step_curvature`` where given, else forward
    over reverse)."""
    ns = s.shape[1]
    if dyn.step_curvature is not None:
        return jax.vmap(lambda x, u, lam: dyn.step_curvature(x, u, lam, dyn.params))(s[:-1], v, costate_next)

    def one(x, u, lam):
        g = jax.grad(lambda y: jnp.dot(lam, dyn.step(y[:ns], y[ns:], dyn.params)))
        h = jax.jacfwd(g)(jnp.concatenate([x, u]))
        return 0.5 * (h + h.T)

    return jax.vmap(one)(s[:-1], v, costate_next)


def extra_node_rows(dyn, s):
    """[N+1, m_extra] the extra states' node constraints (zero columns where there are none)."""
    if is_linear(dyn) or dyn.node_rows is None:
        return jnp.zeros((s.shape[0], 0), s.dtype)
    return jax.vmap(lambda x: dyn.node_rows(x, dyn.params))(s)


def extra_row_names(dyn, s, m: int | None = None) -> tuple:
    """Names of the extra states' node rows (``Nonlinear.row_names``, else 'extra:i'); ``m``:
    their number where known (else traced from the rows at the node states s)."""
    if m is None:
        m = jax.eval_shape(lambda: extra_node_rows(dyn, s)).shape[1]
    names = tuple(getattr(dyn, "row_names", ()) or ())
    return names if len(names) == m else tuple(f"extra:{i}" for i in range(m))


def extra_terminal_rows(dyn, s_n):
    """[r_extra] the extra states' terminal conditions (empty where there are none)."""
    if is_linear(dyn) or dyn.terminal_rows is None:
        return jnp.zeros((0,), s_n.dtype)
    return dyn.terminal_rows(s_n, dyn.params)


__all__ = ["LINEAR", "Linear", "Nonlinear", "StageDynamics", "curvature", "defects", "extra_node_rows", "extra_row_names", "extra_terminal_rows",
           "is_linear", "jacobians", "rollout", "start_extra", "step_of_integrator"]
