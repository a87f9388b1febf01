"""Slosh-aware time-optimal control: the filled cup's first-mode slosh states (``slosh_model``)
as shooting states of the main solver's optimal control problem.

Formulation. The liquid is M first-mode models (``SloshOptions``: by default the
linear theory's frequency omega times 0.90, 0.95 and 1.0, the rim gain G the SPH-calibrated one),
and every slosh row must hold for each of them: robust to the frequency the liquid really has.
The node state s = (q, q', q'', t_e) [3n+1] of ``jaxwaiter.problem`` gets 4 M + 4 extra states
after t_e (``solver.dynamics.Nonlinear``): per model j, e_j = (x1 / L, y1 / L, x1' / (omega_j L),
y1' / (omega_j L)) [4], the slosh mass's displacement xs = (x1, y1) (m) and velocity (m/s) in
the cup frame C, scaled by L = (h_cup - h) / G, the displacement at which the free surface at
the wall reaches the rim (h the filling height), and omega_j L; then the specific force s / g
[3] at the node (carried, so that each interval evaluates the tray's kinematics once: at its
end) and the normalised time tau (the node's place in [0, 1]). One interval's step f(s_k, v_k):
  - the arm's normalised triple integrator, exact (``dynamics.step_of_integrator``);
  - every model's slosh states by ``substeps`` classical RK4 steps of the mechanical model
    xs'' + 2 zeta omega xs' + omega^2 (s_z / g) xs = -s_xy over the interval's t_e / N seconds,
    the specific force s = R^T (a_P - g) at the slosh mass's rest point P (``newton_euler.
    tray_point_specific_force``) going linearly from node k to node k+1 (``slosh_model.rk4_interval``,
    the integration of ``slosh_model.simulate``);
  - the specific force at node k+1, and tau + 1 / N.
The slosh states start at rest (zeros), the specific force at the start pose's. Rows, normalised, <= 0 where they hold (the last three kinds once per model):
  - every rigid row of ``problem.node_constraints`` of the solver's scenario: the filled cup
    (cup and liquid as one rigid body at its rest centre of mass, ``filled_scenario``) is
    lumped into the EE link (``model.payload.mount_on_ee``), so the torques carry it exactly
    and its rigid contact rows are not among the rigid rows (the other cups' are);
  - the filled cup's contact conditions (lift, slip, tip, twist) from the tray's wrench on
    the rigid filled cup plus the slosh reaction (``slosh_model.slosh_wrench``), in the smooth
    form of the rigid problem's rows (``ROW_KINDS``: slip as two squared rows, tip squared);
  - the free surface at the wall below the rim minus ``margin``: (h + G |xs| + margin - h_cup)
    / (h_cup - h), at every node;
  - at the last node (tau = 1), the rim level of the free oscillation left after the stop,
    h + G sqrt(|xs|^2 + |xs'|^2 / omega^2), below the rim minus ``margin`` (-1 elsewhere);
  - the jerk limits and the goal of the rigid problem.
The interior point (``solver/ip.py``, in its slack form: the rows are smooth) linearises f per
interval and adds the costate-weighted curvature of f to its Newton steps, both from the step's
structure (``slosh_step_jacobian``, ``slosh_step_curvature``: only the drive and every model's
RK4 are nonlinear), and the slosh rows' derivatives from theirs (``slosh_node_derivatives``);
``jaxwaiter.solve(..., dynamics=...)`` (``solver/staged.py``) runs it from
the rigid optimum's controls and final time rolled out through f, slowed down until every row
holds strictly, or, where no slowed version does (a rigid optimum that spills), from the
default initial guess.

Shapes: n joints, k cups, N intervals, M models; extra states [N+1, 4 M + 4]; slosh states
z = (xs, xs') [M, N+1, 4].
"""

from __future__ import annotations

import functools
import math
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .._pytree import pytree_dataclass, replace
from ..dynamics.contact import contact_margins, optimiser_rows, required_friction
from ..dynamics.newton_euler import rnea_with_cups, tray_point_specific_force
from ..model.cup import Cup
from ..model.payload import lump_cups
from ..problem import CUP_GROUPS, constraint_layout, integrator_matrices, physical
from ..solver import row_derivatives
from ..solver.dynamics import Nonlinear
from ..solver.row_derivatives import joint_motion
from .geometry import PAPER_CUP, ConicalCup
from .slosh_model import SloshModel, cup_model, rim_height, rk4_interval, slosh_wrench
from .slosh_options import SloshOptions

ROW_KINDS = ("lift:slosh", "slip:slosh", "slip:slosh/cw", "tip:slosh", "twist:slosh", "rim:slosh", "rim_after_stop:slosh")
"""The slosh node rows of one model, as the optimiser sees them (``row_names`` adds the model's
frequency scale): the contact rows in the smooth form of the rigid problem (slip as two squared
rows, one per sense of the twist, tip squared: ``ContactMargins.slip_sides``, ``tip_smooth``)."""
REPORT_KINDS = tuple(f"{g}:slosh" for g in CUP_GROUPS) + ("rim:slosh", "rim_after_stop:slosh")
"""The slosh rows of one model as reported (``slosh_rows_at(..., smooth=False)``): the exact
contact margins (lift, slip, tip, twist, in the units of the rigid margins), then the surface rows."""


def n_extra(n_models: int) -> int:
    """Extra states for ``n_models`` models: (xs / L [2], xs' / (omega L) [2]) per model, the
    specific force / g [3] at the node, tau."""
    return 4 * n_models + 4


def row_names(omega_scales) -> tuple:
    """Names of the slosh node rows: ``ROW_KINDS`` of each model, e.g. 'rim:slosh@0.95'."""
    return tuple(f"{r}@{w:.3g}" for w in omega_scales for r in ROW_KINDS)


def band_models(cup: ConicalCup, fill: float, options: SloshOptions) -> SloshModel:
    """The models of ``options`` for ``cup`` filled to ``fill`` (m), stacked (every field [M]):
    the theory's (``cup_model``) with omega x each scale, the rim gain x ``options.gain_at(fill)``
    and, where given, the damping ``options.zeta``."""
    base = cup_model(cup, fill)
    g = options.gain_at(fill)
    zeta = base.zeta if options.zeta is None else float(options.zeta)
    ms = [replace(base, omega=base.omega * w, rim_gain=base.rim_gain * g, zeta=zeta) for w in options.omega_scales]
    return jax.tree_util.tree_map(lambda *a: jnp.asarray(a, jnp.float64), *ms)


def model_at(models: SloshModel, j: int) -> SloshModel:
    """Model j of the stacked models."""
    return jax.tree_util.tree_map(lambda a: a[j], models)


def filled_scenario(scen, cup_index: int, model: SloshModel):
    """The scenario with the liquid added to cup ``cup_index`` as a rigid mass at its rest
    centre of mass (the slosh mass's motion relative to it enters through ``slosh_wrench``)."""
    if not 0 <= cup_index < scen.n_cups:
        raise ValueError(f"cup_index = {cup_index} is invalid: 0 <= index < {scen.n_cups} (cups {scen.cup_names})")
    c = scen.cups
    m_c, m_l = c.mass[cup_index], model.m_liquid
    com = (m_c * c.com_height[cup_index] + m_l * model.h_com) / (m_c + m_l)
    cups = replace(c, mass=c.mass.at[cup_index].add(m_l), com_height=c.com_height.at[cup_index].set(com))
    return replace(scen, cups=cups)


def _one_cup(cups: Cup, i: int) -> Cup:
    """Cup ``i`` of the stacked cups, as a stack of one."""
    return jax.tree_util.tree_map(lambda a: a[i : i + 1], cups)


def lumped_scenario(fs, cup_index: int):
    """The solver's scenario: the filled scenario ``fs`` with the filled cup (a rigid body of the
    cup and the liquid at rest) fixed to the EE link instead of standing among the cups, so that
    the torques include it and its contact rows are the slosh rows alone (``lump_cups``)."""
    return lump_cups(fs, [cup_index])


@pytree_dataclass
class SloshParams:
    """Numbers of the slosh step and rows (traced)."""

    robot: Any
    """The arm (its kinematics move the tray)."""
    cup: Cup
    """The filled cup as a rigid body (stack of one)."""
    models: SloshModel
    """The first-mode mechanical models of the filling, stacked (every field [M])."""
    r_slosh: Any
    """[3] rest point P of the slosh mass in the tray frame E (m)."""
    length: Any
    """[] L: slosh displacement (m) that brings the free surface at the wall to the rim."""
    margin: Any
    """[] distance (m) the surface keeps below the rim."""
    n_intervals: Any
    """[] N, as a number (the last node is where tau = 1)."""
    slip_twist_coupling: Any
    """[] the contact model's coupling c of the scenario."""


def _state_scale(omega, length):
    """[..., 4] what one unit of each scaled slosh state stands for, (L, L, omega L, omega L)
    (m, m, m/s, m/s), for the models' frequencies ``omega`` [...]."""
    one = jnp.ones_like(omega)
    return jnp.stack([one, one, omega, omega], axis=-1) * length


def slosh_states(e, p: SloshParams):
    """Physical slosh states z = (xs, xs') [..., M, 4] (m, m/s) of the scaled extra states e
    [..., >= 4 M] (the first 4 M)."""
    M = p.models.omega.shape[0]
    ez = e[..., : 4 * M].reshape(e.shape[:-1] + (M, 4))
    return ez * _state_scale(p.models.omega, p.length).reshape((1,) * (ez.ndim - 2) + (M, 4))


def _drive(s, n: int, p: SloshParams):
    """[3] the specific force (m/s^2) at the slosh mass at node state s (component Newton-Euler
    forward pass, ``newton_euler.tray_point_specific_force``)."""
    return _drive_of_motion(p, n)(joint_motion(s, n))


def _drive_state(s, n: int, M: int, p: SloshParams):
    """[3] the specific force (m/s^2) at the node, carried as extra states (scaled by 1 / g)."""
    return s[3 * n + 1 + 4 * M : 3 * n + 4 + 4 * M] * p.models.g[0]


def _model_step(md: SloshModel, y, length, N: int, substeps: int):
    """One model's scaled slosh states [4] at the interval's end from y = (e_j [4] its scaled
    states at the start, s_a [3] the drive at the start, s_b [3] the drive at the end (m/s^2),
    t_e) [11]: ``substeps`` RK4 steps over t_e / N seconds (``slosh_model.rk4_interval``)."""
    scale = _state_scale(md.omega, length)
    return rk4_interval(md, y[:4] * scale, y[4:7], y[7:10], y[10] / N, substeps) / scale


class _StepParts(NamedTuple):
    """The pieces of one slosh step at (s, v): the end node's joint state ``x`` [3n+1] (the exact
    integrator step), the inputs ``y`` [M, 11] of every model's ``_model_step``, the
    drive at the end ``s_b`` [3] (m/s^2) and the constant map ``l_map`` [4 M + 3 + 3n + 1, ns + nv]
    from (s, v) to (e [4 M], s_a / g [3], x)."""

    x: Any
    y: Any
    s_b: Any
    l_map: Any


def _step_parts(s, v, p: SloshParams, N: int) -> _StepParts:
    """``_StepParts`` at (s, v)."""
    n = v.shape[-1]
    M = p.models.omega.shape[0]
    nh, ns, nv = 3 * n + 1, s.shape[0], v.shape[0]
    a, b = integrator_matrices(n, N, dtype=s.dtype)
    x = a @ s[:nh] + b @ v
    s_b = _drive(x, n, p)
    ez = s[nh : nh + 4 * M].reshape(M, 4)
    s_a = _drive_state(s, n, M, p)
    y = jax.vmap(lambda e: jnp.concatenate([e, s_a, s_b, x[3 * n : 3 * n + 1]]))(ez)
    nq = 4 * M + 3 + nh
    eye = jnp.eye(4 * M + 3, dtype=s.dtype)
    l_map = (jnp.zeros((nq, ns + nv), s.dtype).at[: 4 * M + 3, nh : nh + 4 * M + 3].set(eye)
             .at[4 * M + 3 :, :nh].set(a).at[4 * M + 3 :, ns:].set(b))
    return _StepParts(x, y, s_b, l_map)


def _input_maps(j_h, M: int, nh: int, g, dtype):
    """[M, 11, 4 M + 3 + nh] K_j = d y_j / d(e, s_a / g, x) for every model j, from the drive's
    Jacobian ``j_h`` [3, nh] in the end node x."""
    nq = 4 * M + 3 + nh
    e_t = jnp.zeros((nh,), dtype).at[nh - 1].set(1.0)

    def k_model(j):
        rows_e = jnp.zeros((4, nq), dtype).at[:, 4 * j : 4 * j + 4].set(jnp.eye(4, dtype=dtype))
        rows_a = jnp.zeros((3, nq), dtype).at[:, 4 * M : 4 * M + 3].set(g * jnp.eye(3, dtype=dtype))
        rows_b = jnp.zeros((3, nq), dtype).at[:, 4 * M + 3 :].set(j_h)
        row_t = jnp.zeros((1, nq), dtype).at[0, 4 * M + 3 :].set(e_t)
        return jnp.concatenate([rows_e, rows_a, rows_b, row_t])

    return jnp.stack([k_model(j) for j in range(M)])


@functools.lru_cache(maxsize=None)
def slosh_step(N: int, substeps: int):
    """The ``Nonlinear`` step f(s, v, params) for N intervals and ``substeps`` RK4 steps per
    interval (one function per pair: its identity keys the compiled program)."""

    def step(s, v, p: SloshParams):
        n = v.shape[-1]
        # the drive at node k is carried from the step before (one kinematic pass per interval)
        parts = _step_parts(s, v, p, N)
        e1 = jax.vmap(lambda md, y: _model_step(md, y, p.length, N, substeps))(p.models, parts.y)
        tau = s[-1:] + 1.0 / N
        return jnp.concatenate([parts.x, e1.reshape(-1), parts.s_b / p.models.g[0], tau])

    return step


@functools.lru_cache(maxsize=None)
def slosh_step_jacobian(N: int, substeps: int):
    """The ``Nonlinear.step_jacobian`` of ``slosh_step(N, substeps)``: (f, df/d(s, v)) from the
    step's structure instead of 41 forward tangents through the whole step (the arm's kinematics
    and every model's RK4) on the paper's arm: the joint part and tau are linear; the drive at the
    end is h(x) of the end node x = A s + B v (one pass of 3n + 1 tangents through the forward
    pass of ``newton_euler.tray_point_specific_force``), and each model's states at the end
    depend on its own 4 states and the 7 shared inputs (11 tangents through its RK4), so
        d e1_j = J_j K_j L,   d (s_b / g) = (J_h / g) L_x,
    J_j = d e1_j / d y_j, K_j and L the maps of ``_input_maps`` and ``_StepParts``. Equal to
    forward-mode autodiff of the step (tests/test_slosh_ocp.py)."""

    def jacobian(s, v, p: SloshParams):
        n = v.shape[-1]
        M = p.models.omega.shape[0]
        nh = 3 * n + 1
        g = p.models.g[0]
        parts = _step_parts(s, v, p, N)
        x, s_b = parts.x, parts.s_b
        _, j_h, _, _ = _drive_jacobian(x, n, p)  # [3, nh] (its value is s_b: one program computes it once)

        def one(md, y):
            return jax.jacfwd(lambda yy: (lambda e: (e, e))(_model_step(md, yy, p.length, N, substeps)), has_aux=True)(y)

        j_y, e1 = jax.vmap(one)(p.models, parts.y)  # [M, 4, 11], [M, 4]
        ks = _input_maps(j_h, M, nh, g, s.dtype)
        l_x = parts.l_map[4 * M + 3 :]
        j_e = jnp.einsum("mik,mkq,qa->mia", j_y, ks, parts.l_map).reshape(4 * M, -1)
        e_tau = jnp.zeros((1, l_x.shape[1]), s.dtype).at[0, s.shape[0] - 1].set(1.0)
        jac = jnp.concatenate([l_x, j_e, (j_h / g) @ l_x, e_tau])
        f = jnp.concatenate([x, e1.reshape(-1), s_b / g, s[-1:] + 1.0 / N])
        return f, jac

    return jacobian


def _drive_of_motion(p: SloshParams, n: int):
    """The drive h as a function of the joint motion (q, qd, qdd) [3n]."""
    return lambda pp: tray_point_specific_force(p.robot, pp[:n], pp[n : 2 * n], pp[2 * n :], p.r_slosh)


def _drive_jacobian(x, n: int, p: SloshParams):
    """(h(x) [3], J_h [3, 3n+1], dh/dp [3, 3n], dp/dx [3n, 3n+1]) of the drive h(x) =
    ``_drive(x)`` at the node state x [3n+1], through the joint motion p = (q, qd, qdd)(x): 3n
    forward tangents. The step's Jacobian and its curvature call it alike at the same end node,
    so that one program computes it once."""
    pv = joint_motion(x, n)
    h, lin = jax.linearize(_drive_of_motion(p, n), pv)
    j_p = jax.vmap(lin, out_axes=1)(jnp.eye(3 * n, dtype=x.dtype))  # [3, 3n]
    pmat = jax.jacfwd(lambda xx: joint_motion(xx, n))(x)  # [3n, 3n+1]
    return h, j_p @ pmat, j_p, pmat


def _drive_curvature(x, w, n: int, p: SloshParams):
    """(J_h [3, 3n+1], the Hessian [3n+1, 3n+1] of w^T h) of the drive h(x) at the node state x
    (``_drive_jacobian``): h is affine in qdd, so the Hessian of w^T h in p needs 2n
    forward-over-reverse tangents (along q and qd), then the chain rule through p(x)."""
    _, j_h, j_p, pmat = _drive_jacobian(x, n, p)
    pv = joint_motion(x, n)
    drive_p = _drive_of_motion(p, n)
    grad = jax.grad(lambda pp: jnp.dot(w, drive_p(pp)))
    cols = jax.vmap(lambda t_: jax.jvp(grad, (pv,), (t_,))[1])(jnp.eye(3 * n, dtype=x.dtype)[: 2 * n])  # [2n, 3n]
    h_p = jnp.zeros((3 * n, 3 * n), x.dtype).at[: 2 * n, :].set(cols).at[:, : 2 * n].set(cols.T)
    g_p = j_p.T @ w
    h = pmat.T @ h_p @ pmat + jax.hessian(lambda xx: jnp.dot(g_p, joint_motion(xx, n)))(x)
    return j_h, h


@functools.lru_cache(maxsize=None)
def slosh_step_curvature(N: int, substeps: int):
    """The ``Nonlinear.step_curvature`` of ``slosh_step(N, substeps)``: the Hessian
    [ns + nv, ns + nv] of lambda^T f(s, v) for the costate lambda [ns], from the step's structure
    instead of forward-over-reverse autodiff of the whole step (41 tangents through every
    model's RK4 and the arm's kinematics on the paper's arm). The step is linear in (s, v) apart
    from psi(y) = lambda_z^T e(z1) + lambda_b^T s_b / g, a function of y = (e [4 M] the scaled
    slosh states, s_a [3] the carried drive, s_b [3] the drive at the interval's end, t_e), with
    s_b = h(x) the specific force at the end node x = A s + B v (the exact integrator step) and
    each model's z1 depending on its own 4 states and the 7 shared numbers only. So
        d2(lambda^T f) = L^T (K^T d2psi K + sum_i (dpsi / ds_b,i) d2h_i) L,
    L the constant map (s, v) -> (e, s_a / g, x), K = d y / d(e, s_a / g, x): per model an
    11 x 11 Hessian (11 tangents through its RK4) and one pass of 19 tangents through the drive
    (the forward pass of ``newton_euler.tray_point_specific_force``) for its Jacobian and its
    weighted Hessian together. Equal to the autodiff Hessian (tests/test_slosh_ocp.py)."""

    def curvature(s, v, lam, p: SloshParams):
        n = v.shape[-1]
        M = p.models.omega.shape[0]
        nh = 3 * n + 1
        g = p.models.g[0]
        parts = _step_parts(s, v, p, N)
        lam_z = lam[nh : nh + 4 * M].reshape(M, 4)
        lam_b = lam[nh + 4 * M : nh + 4 * M + 3]

        def model_curvature(md, lz, y):
            # one model's share of psi: its gradient and Hessian in y [11]; e1 is affine in the
            # model's own states e_j (a linear oscillator: RK4 is linear in its start), so the
            # (e_j, e_j) block is zero and 7 tangents (s_a, s_b, t_e) give the rest
            grad = jax.grad(lambda yy: jnp.dot(lz, _model_step(md, yy, p.length, N, substeps)))
            gs, cols = jax.vmap(lambda t_: jax.jvp(grad, (y,), (t_,)))(jnp.eye(11, dtype=y.dtype)[4:])  # [7, 11]
            return gs[0], jnp.zeros((11, 11), y.dtype).at[4:, :].set(cols).at[:, 4:].set(cols.T)

        grads, hess = jax.vmap(model_curvature)(p.models, lam_z, parts.y)
        w_b = jnp.sum(grads[:, 7:10], axis=0) + lam_b / g  # dpsi / ds_b
        j_h, h_wh = _drive_curvature(parts.x, w_b, n, p)
        ks = _input_maps(j_h, M, nh, g, s.dtype)
        h_q = jnp.einsum("mik,mij,mjl->kl", ks, hess, ks)
        h_q = h_q.at[4 * M + 3 :, 4 * M + 3 :].add(h_wh)
        h = parts.l_map.T @ h_q @ parts.l_map
        return 0.5 * (h + h.T)

    return curvature


def residual_amplitude_rim(model: SloshModel, z_end):
    """Highest rim level of the free oscillation left after the stop (m)."""
    w = model.omega
    amp = jnp.sqrt(jnp.sum(jnp.square(z_end[:2])) + jnp.sum(jnp.square(z_end[2:])) / (w * w) + 1e-12)
    return model.fill + model.rim_gain * amp


def _rows_of_wrench(p: SloshParams, wrench, z, last, drive, smooth: bool = True):
    """The slosh rows at one node from the tray's wrench on the rigid filled cup ``wrench``
    [1, 6], the slosh states z [M, 4] (physical), whether it is the last node and the specific
    force ``drive`` [3] at the slosh mass (``slosh_rows_at``)."""

    def one(md, zj):
        m = contact_margins(wrench + slosh_wrench(md, zj, drive)[None], p.cup, slip_twist_coupling=p.slip_twist_coupling)
        span = md.h_cup - md.fill
        rim = (rim_height(md, zj) + p.margin - md.h_cup) / span
        after = (residual_amplitude_rim(md, zj) + p.margin - md.h_cup) / span
        contact = list(optimiser_rows(m)) if smooth else [m.lift, m.slip, m.tip, m.twist]
        return jnp.concatenate(contact + [rim[None], jnp.where(last, after, -1.0)[None]])

    return jax.vmap(one)(p.models, z).reshape(-1)


def slosh_rows_at(p: SloshParams, q, qd, qdd, z, last, drive=None, smooth: bool = True):
    """The slosh rows at one node from the joint motion, the slosh states z [M, 4] (physical),
    whether it is the last node and the specific force ``drive`` [3] at the slosh mass (None:
    from the joint motion): [7 M] the optimiser's (``ROW_KINDS``, ``smooth``), or [6 M] with
    the exact contact margins (``REPORT_KINDS``, ``smooth=False``)."""
    _, wrench = rnea_with_cups(p.robot, p.cup, q, qd, qdd)
    drive = tray_point_specific_force(p.robot, q, qd, qdd, p.r_slosh) if drive is None else drive
    return _rows_of_wrench(p, wrench, z, last, drive, smooth)


def _is_last(s, p: SloshParams):
    """Whether node state s is the last node's (tau = 1)."""
    return s[-1] > 1.0 - 0.5 / p.n_intervals


def slosh_node_rows(s, p: SloshParams):
    """The ``Nonlinear`` node rows g(s, params) [7 M] (``ROW_KINDS``) of the filled cup (module doc)."""
    M = p.models.omega.shape[0]
    n = (s.shape[0] - 1 - n_extra(M)) // 3
    ph = physical(s, n)
    return slosh_rows_at(p, ph.q, ph.qd, ph.qdd, slosh_states(s[3 * n + 1 : 3 * n + 1 + 4 * M], p), _is_last(s, p),
                         _drive_state(s, n, M, p))


def slosh_node_derivatives(s, zd, p: SloshParams):
    """The ``Nonlinear.node_derivatives`` of ``slosh_node_rows``: (g, dg/ds, Hessian of zd^T g)
    at node state s [ns] for the duals zd [7 M], from the rows' structure instead of
    forward-over-reverse autodiff through the Newton-Euler pass along all ns tangents. The rows
    are g = m(u), u = (e, s_a / g [4 M + 3], W [6]), cheap functions of the scaled slosh
    states, the carried drive (both states) and the tray's wrench W(p) on the rigid filled cup,
    which depends on the joint motion p = (q, qd, qdd)(x) [3n] alone and is affine in qdd
    (Newton-Euler): ``solver.row_derivatives.derivatives`` with the slosh states and the drive
    read directly and Y = W. Equal to autodiff of the rows (tests/test_slosh_ocp.py)."""
    M = p.models.omega.shape[0]
    n = (s.shape[0] - 1 - n_extra(M)) // 3
    nh, nu = 3 * n + 1, 4 * M + 3
    g = p.models.g[0]
    last = _is_last(s, p)

    def rows(u):
        return _rows_of_wrench(p, u[nu:].reshape(1, 6), slosh_states(u[: 4 * M], p), last, u[4 * M : nu] * g)

    def w_of(pp):
        return rnea_with_cups(p.robot, p.cup, pp[:n], pp[n : 2 * n], pp[2 * n :])[1].reshape(-1)

    return row_derivatives.derivatives(rows, w_of, s, zd, np.arange(nh, nh + nu), n)


def _slosh_min_friction(p: SloshParams, q, qd, qdd, z):
    """The smallest friction coefficient at which the filled cup's slip and twist conditions
    hold at every node [N+1] for every model, the slosh reaction included (``required_friction``
    of the tray's wrench on the rigid filled cup plus ``slosh_wrench``; z [N+1, M, 4])."""

    def at_node(qk, qdk, qddk, zk):
        _, wrench = rnea_with_cups(p.robot, p.cup, qk, qdk, qddk)
        drive = tray_point_specific_force(p.robot, qk, qdk, qddk, p.r_slosh)
        w = wrench[None] + jax.vmap(lambda md, zj: slosh_wrench(md, zj, drive))(p.models, zk)[:, None]  # [M, 1, 6]
        return jnp.max(required_friction(w, p.cup, p.slip_twist_coupling))

    return jnp.max(jax.vmap(at_node)(q, qd, qdd, z))


class SloshProblem(NamedTuple):
    """The slosh-aware problem of one filling: the filled scenario ``filled`` (every cup, for
    reports), the solver's scenario ``lumped`` (``lumped_scenario``), the stage dynamics
    ``dynamics``, the theory's ``model``, the stacked ``models`` of the rows (``band_models``),
    the filled cup's index ``cup_index`` and the ``options``."""

    filled: Any
    lumped: Any
    dynamics: Nonlinear
    model: SloshModel
    cup_index: int
    models: SloshModel = None
    options: SloshOptions = None


def slosh_problem(scen, fill: float, *, cup_index: int | None = None, cup: ConicalCup = PAPER_CUP, margin: float = 0.005,
                  substeps: int = 4, slosh: SloshOptions | None = None) -> SloshProblem:
    """The slosh-aware problem for cup ``cup_index`` (default: the last cup, the paper's cup 2)
    filled to ``fill`` (m), the surface kept ``margin`` (m) below the rim by every model of
    ``slosh`` (default ``SloshOptions()``: the calibrated band)."""
    if scen.path_following:
        raise ValueError("path_following = True is invalid for the slosh-aware problem: point to point only")
    if not isinstance(substeps, int) or substeps < 1:
        raise ValueError(f"substeps = {substeps!r} is invalid: an integer >= 1")
    opts = SloshOptions() if slosh is None else slosh
    ci = scen.n_cups - 1 if cup_index is None else int(cup_index)
    model = cup_model(cup, fill)
    if not 0.0 <= margin < model.h_cup - model.fill:
        raise ValueError(f"margin = {margin} is invalid: 0 <= margin < h_cup - fill = {model.h_cup - model.fill:.4f} m")
    models = band_models(cup, fill, opts)
    fs = filled_scenario(scen, ci, model)
    ls = lumped_scenario(fs, ci)
    xy = fs.cups.position[ci]
    r_p = jnp.concatenate([xy, jnp.reshape(jnp.asarray(model.h_slosh, xy.dtype), (1,))])
    f64 = lambda x: jnp.asarray(x, jnp.float64)  # noqa: E731
    length = (model.h_cup - model.fill) / (model.rim_gain * opts.gain_at(fill))
    params = SloshParams(ls.robot, _one_cup(fs.cups, ci), models, r_p, f64(length), f64(margin), f64(float(scen.N)),
                         f64(fs.slip_twist_coupling))
    M = len(opts.omega_scales)
    zero = jnp.zeros(ls.robot.n_joints, jnp.float64)
    drive0 = tray_point_specific_force(ls.robot, jnp.asarray(scen.q0, jnp.float64), zero, zero, r_p) / model.g
    start = jnp.concatenate([jnp.zeros(4 * M), drive0, jnp.zeros(1)])
    dyn = Nonlinear(step=slosh_step(int(scen.N), substeps), params=params, n_extra=n_extra(M), start_extra=start,
                    node_rows=slosh_node_rows, node_derivatives=slosh_node_derivatives, row_names=row_names(opts.omega_scales),
                    step_jacobian=slosh_step_jacobian(int(scen.N), substeps),
                    step_curvature=slosh_step_curvature(int(scen.N), substeps))
    return SloshProblem(fs, ls, dyn, model, ci, models, opts)


class SloshAwareResult(NamedTuple):
    """Result of ``solve_slosh_aware``: node states ``s`` [N+1, 3n+1], controls ``v``, ``t_e``
    (s), slosh states ``z`` [M, N+1, 4] (m, m/s) of every model, the highest rim level
    ``rim_max`` (m, incl. after the stop, the highest over the models), the largest violation ``max_violation`` (normalised, every row), ``success``
    (converged), ``message``, interior-point iterations ``nit``, ``solve_time`` (s), the KKT
    residual ``kkt`` and the main solver's ``Solution`` of the lumped scenario ``solution``."""

    s: Any
    v: Any
    t_e: float
    z: Any
    rim_max: float
    max_violation: float
    success: bool
    message: str
    nit: int
    solve_time: float
    kkt: float = math.nan
    solution: Any = None


def band_rim_max(models: SloshModel, z) -> float:
    """Highest rim level (m) over the models' slosh states z [M, T, 4], the free oscillation
    after the last sample included."""
    during = jax.vmap(rim_height)(models, z)
    after = jax.vmap(residual_amplitude_rim)(models, z[:, -1])
    return max(float(jnp.max(during)), float(jnp.max(after)))


def solve_slosh_aware(scen, fill: float, init=None, *, cup_index: int | None = None, cup: ConicalCup = PAPER_CUP,
                      margin: float = 0.005, substeps: int = 4, options=None,
                      slosh: SloshOptions | None = None) -> SloshAwareResult:
    """Slosh-aware time-optimal motion for cup ``cup_index`` filled to ``fill`` (m) by the main
    solver (``jaxwaiter.solve`` with the slosh dynamics of every model of ``slosh``), from
    ``init`` (a rigid ``Solution`` at the same N: its controls and final time, slowed down where
    the slosh rows need it; None: the default initial guess); ``options``: the ``SolverOptions``
    (its iteration cap and first barrier parameter replaced by ``slosh.max_iterations`` and
    ``slosh.mu_init``; the interior point's slack form
    unless ``options.ip.slacks`` says otherwise)."""
    from ..solver.options import SolverOptions
    from ..solver.solve import solve

    prob = slosh_problem(scen, fill, cup_index=cup_index, cup=cup, margin=margin, substeps=substeps, slosh=slosh)
    opts = (options or SolverOptions()).with_ip(max_iterations=prob.options.max_iterations, mu_init=prob.options.mu_init)
    if opts.ip.slacks is None:  # the slack form: the rows are smooth (``ROW_KINDS``)
        opts = opts.with_ip(slacks=True)
    sol = solve(prob.lumped, options=opts, init=init, dynamics=prob.dynamics)
    z = jnp.moveaxis(slosh_states(jnp.asarray(sol.extra_states), prob.dynamics.params), 1, 0)
    rim = band_rim_max(prob.models, z)
    return SloshAwareResult(sol.s, sol.v, float(sol.t_e), z, rim, float(sol.max_violation), bool(sol.success), sol.message,
                            int(sol.inner_iterations), float(sol.solve_time), float(sol.kkt), sol)


def as_solution(scen, fill: float, res: SloshAwareResult, cup_index: int | None = None, cup: ConicalCup = PAPER_CUP,
                margin: float = 0.005, slosh: SloshOptions | None = None):
    """(filled scenario, ``jaxwaiter.Solution`` of it) for the slosh-aware trajectory, for
    ``write_solution`` and ``jaxwaiter slosh``: every cup's rows, the filled cup's contact
    margins and its smallest friction coefficient with the slosh reaction (from ``res.z``, the
    tightest over the models of ``slosh``, at the nodes), status, KKT residual, iterations and
    times of the solve (``res.solution``; without one, status 0 only where ``res.success`` and
    the violation <= 1e-6)."""
    from ..problem import constraint_names
    from ..solver.types import Multipliers, SolverState
    from ..solver.kkt import constraints as rigid_constraints
    from ..solver.solution import Solution
    from ..solver.postprocess import postprocess
    from .._xla import jit as xla_jit

    ci = scen.n_cups - 1 if cup_index is None else int(cup_index)
    model = cup_model(cup, fill)
    fs = filled_scenario(scen, ci, model)
    s, v = jnp.asarray(res.s), jnp.asarray(res.v)
    c = rigid_constraints(fs, s, v)
    lam = Multipliers(jnp.zeros_like(c.node), jnp.zeros_like(c.interval), jnp.zeros_like(c.terminal))
    st = SolverState(s=s, v=v, lam=lam, rho=jnp.asarray(1.0), reg=jnp.asarray(0.0), outer=jnp.asarray(res.nit),
                     inner_total=jnp.asarray(res.nit), violation=jnp.asarray(res.max_violation), kkt=jnp.asarray(res.kkt),
                     status=jnp.asarray(0), done=jnp.asarray(True), stall=jnp.asarray(0), still=jnp.asarray(0))
    post = xla_jit(postprocess, static_argnums=(2,))(fs, st, 10)
    extra = None
    if res.z is not None:
        # the filled cup's contact rows with the slosh reaction replace its rigid ones
        prob = slosh_problem(scen, fill, cup_index=ci, cup=cup, margin=margin, slosh=slosh)
        p = prob.dynamics.params
        N = fs.N
        last = jnp.arange(N + 1) == N
        z_nodes = jnp.moveaxis(jnp.asarray(res.z), 0, 1)  # [N+1, M, 4]
        rows = jax.jit(jax.vmap(lambda q, qd, qdd, z, l: slosh_rows_at(p, q, qd, qdd, z, l, smooth=False)))(
            post["q"], post["qd"], post["qdd"], z_nodes, last)
        contact = jnp.max(rows.reshape(N + 1, -1, len(REPORT_KINDS))[:, :, :4], axis=1)
        layout = constraint_layout(fs)
        cols = jnp.asarray([layout.row(g, fs.cup_names[ci]) for g in CUP_GROUPS] + [layout.row("slip", f"{fs.cup_names[ci]}/cw")])
        node = post["node_margins"].at[:, cols].set(jnp.concatenate([contact, contact[:, 1:2]], axis=1))  # both slip rows
        mu = post["min_friction"].at[ci].set(jax.jit(lambda *a: _slosh_min_friction(p, *a))(post["q"], post["qd"], post["qdd"], z_nodes))
        post.update(node_margins=node, min_friction=mu)
        extra = z_nodes.reshape(N + 1, -1)
    sol = res.solution
    ok = int(sol.status) if sol is not None else (0 if res.success and res.max_violation <= 1e-6 else 1)
    # between the nodes: the solve's own fine grid (every rigid row but the filled cup's, whose
    # contact with the slosh reaction is held at the nodes); the filled scenario's fine grid
    # would check the filled cup without its slosh reaction, a condition the problem does not have
    fine = post["max_violation_fine"] if sol is None else sol.max_violation_fine
    post.update(max_violation=jnp.asarray(res.max_violation), max_violation_fine=jnp.maximum(fine, res.max_violation))
    if sol is not None:
        post.update(stationarity=sol.stationarity, complementarity=sol.complementarity)
    reason = (f"slosh-aware (slosh states as shooting states of the interior point), fill {fill * 1e3:.1f} mm"
              + (f": {sol.reason}" if sol is not None and sol.reason else ""))
    return fs, Solution(
        status=jnp.asarray(ok), multipliers=lam, kkt=jnp.asarray(res.kkt), outer_iterations=jnp.asarray(res.nit),
        inner_iterations=jnp.asarray(res.nit), rho=jnp.asarray(1.0), s=s, v=v, extra_states=extra,
        compile_time=float(sol.compile_time) if sol is not None else 0.0, solve_time=res.solve_time,
        constraint_names=tuple(constraint_names(fs)), joint_names=fs.robot.joint_names, cup_names=fs.cup_names,
        reason=reason, **post,
    )
