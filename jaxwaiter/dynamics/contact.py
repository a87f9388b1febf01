"""Contact wrenches of the cups in the tray frame and the four contact conditions.

Margins are normalised and read ``<= 0`` where a condition holds: forces by m G_REF, moments
by m G_REF r0. Square roots carry a small ``eps`` (relative to m G_REF) inside, which keeps
the gradient defined at zero tangential force and makes the margin conservative by at most
eps.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax.numpy as jnp

from .._config import G_REF
from ..errors import field_error
from ..model.cup import Cup
from ..model.robot import Robot
from .inverse_dynamics import cup_wrenches_from_motion
from .kinematics import link_motion

TWIST_FACTOR = 2.0 / 3.0
"""Torsional friction of a uniformly loaded disc: |M_z| <= (2/3) mu0 r0 f_z."""

CONTACT_MODELS = {"coupled": 1.0, "paper": 0.0}
"""Named contact models -> the slip-twist coupling c of ``contact_margins``. "coupled" (the
default): |f_t| + |M_z| / ((2/3) r0) <= mu0 f_z, the straight line between pure sliding and pure
twisting, which holds the cups of a real (or MuJoCo's) footprint at mu0; "paper": the paper's
separate conditions |f_t| <= mu0 f_z and |M_z| <= (2/3) mu0 r0 f_z, whose optimum uses both at
once and slides at mu0."""

DEFAULT_CONTACT_MODEL = "coupled"
"""The contact model of a scenario that names none."""


def contact_model_coupling(name, field: str = "ocp.contact_model") -> float:
    """The coupling c of the contact model ``name``; an unknown name is an error naming ``field``."""
    if not isinstance(name, str) or name not in CONTACT_MODELS:
        raise field_error(field, name, f"one of {sorted(CONTACT_MODELS)} (coupled: |f_t| + |M_z| / ((2/3) r0) <= mu0 f_z, "
                          "holds in MuJoCo at mu0; paper: the paper's separate slip and twist conditions)")
    return CONTACT_MODELS[name]


def contact_model_name(slip_twist_coupling) -> str:
    """The name of the contact model with coupling c (``"coupling c"`` for a c between the named ones)."""
    c = float(slip_twist_coupling)
    for name, value in CONTACT_MODELS.items():
        if c == value:
            return name
    return f"coupling {c:g}"


def required_friction(wrench_tray, cups: Cup, slip_twist_coupling=1.0):
    """[..., k] smallest friction coefficient at which each wrench [..., k, 6] (tray frame) meets
    the slip and twist conditions of coupling c: max((|f_t| + c |M_z| / ((2/3) r0)) / f_z,
    |M_z| / ((2/3) r0 f_z)) (exact norms, no eps); inf where f_z <= 0 (the cup lifts)."""
    sq = jnp.sum(wrench_tray[..., 0:2] ** 2, axis=-1)
    f_t = jnp.where(sq > 0, jnp.sqrt(jnp.where(sq > 0, sq, 1.0)), 0.0)  # |f_t| with a finite derivative at 0
    f_z = wrench_tray[..., 2]
    twist_use = jnp.abs(wrench_tray[..., 5]) / jnp.broadcast_to(TWIST_FACTOR * cups.footprint_radius, f_z.shape)
    need = jnp.maximum(f_t + slip_twist_coupling * twist_use, twist_use)
    return jnp.where(f_z > 0, need / jnp.where(f_z > 0, f_z, 1.0), jnp.inf)


class ContactMargins(NamedTuple):
    """Normalised margins [..., k] of the four conditions; each holds where <= 0."""

    lift: Any
    """-f_z / (m g): non-lifting."""
    slip: Any
    """(|f_t| + c |M_z| / ((2/3) r0) - mu0 f_z) / (m g): non-slipping (c: slip_twist_coupling, ``CONTACT_MODELS``)."""
    tip: Any
    """(|(M_x, M_y)| - r0 f_z) / (m g r0): non-tipping."""
    twist: Any
    """(|M_z| - (2/3) mu0 r0 f_z) / (m g r0): non-twisting."""
    slip_sides: Any
    """[..., k, 2] the slip condition as two smooth rows, one per sense of the twist, with the
    friction budgets b+- = mu0 f_z -+ c M_z / ((2/3) r0): (|f_t|^2 - b+-^2) / (2 mu0 (m g)^2),
    equal to (|f_t| - b+-) / (m g) to first order where b+- = mu0 m g. Both hold exactly where
    ``slip`` (without its eps) does, given the twist condition (which keeps b+- >= 0 for c <= 1).
    The optimiser uses these: |M_z| has a kink at M_z = 0, where the coupled slip condition can
    be active, and |f_t| has one at f_t = 0, where a cup at rest on a level tray sits, a few
    percent from its limit when friction is low; a Newton step that crosses a kink is
    mispredicted to first order (the squares are smooth)."""
    tip_smooth: Any
    """[..., k] the tip condition as a smooth row: (|M_t|^2 - (r0 f_z)^2) / (2 (m g r0)^2), equal
    to ``tip`` to first order at the limit where f_z = m g; holds exactly where ``tip`` (without
    its eps) does, given the lift condition (f_z >= 0). |M_t| has a kink at rest (M_t = 0),
    where a tall or heavy cup starts close to its limit."""


def contact_wrenches_tray(robot: Robot, cups: Cup, q, qd, qdd):
    """[k, 6] (f_x, f_y, f_z, M_x, M_y, M_z): force and moment the tray exerts on each cup, at
    its footprint centre P, in the tray frame E."""
    g6 = jnp.concatenate([jnp.zeros(3), -robot.gravity])
    force, moment, r = cup_wrenches_from_motion(robot, link_motion(robot, q, qd, qdd, base_acc=g6), cups)
    return jnp.concatenate([force @ r, moment @ r], axis=-1)


def _smooth_norm(x, eps):
    return jnp.sqrt(jnp.sum(x * x, axis=-1) + eps * eps)


def contact_margins(wrench_tray, cups: Cup, eps: float = 1e-6, slip_twist_coupling=1.0) -> ContactMargins:
    """The four conditions (docs/formulation.md, cup conditions) from wrenches [k, 6] in the tray frame.

    ``slip_twist_coupling`` c in [0, 1] couples sliding and twisting in the slip condition:
    |f_t| + c |M_z| / ((2/3) r0) <= mu0 f_z. c = 0 is the paper's (separate conditions); c = 1
    is the straight line between pure sliding (mu0 f_z) and pure twisting ((2/3) mu0 r0 f_z),
    which lies inside the true limit surface of any convex footprint (convexity), so it is
    conservative. A real footprint lies between the two: with both at their separate limits it
    slides (MuJoCo's footprint of the verification does at mu_sim = mu0). ``CONTACT_MODELS`` names c = 1 and c = 0."""
    f_t, f_z = wrench_tray[..., 0:2], wrench_tray[..., 2]
    m_t, m_z = wrench_tray[..., 3:5], wrench_tray[..., 5:6]
    fs = cups.mass * G_REF
    ms = fs * cups.footprint_radius
    lift = -f_z / fs
    sliding = _smooth_norm(f_t, eps * fs) - cups.mu0 * f_z  # |f_t| - mu0 f_z
    per_twist = slip_twist_coupling / (TWIST_FACTOR * cups.footprint_radius)
    slip = (sliding + per_twist * _smooth_norm(m_z, eps * ms)) / fs
    tip = (_smooth_norm(m_t, eps * ms) - cups.footprint_radius * f_z) / ms
    twist = (_smooth_norm(m_z, eps * ms) - TWIST_FACTOR * cups.mu0 * cups.footprint_radius * f_z) / ms
    # the optimiser's rows: squares instead of the norms' kinks (``ContactMargins.slip_sides``)
    turn = per_twist * m_z[..., 0]
    f_t2 = jnp.sum(f_t * f_t, axis=-1)
    budget_ccw, budget_cw = cups.mu0 * f_z - turn, cups.mu0 * f_z + turn
    slip_scale = 2.0 * cups.mu0 * fs * fs
    sides = jnp.stack([(f_t2 - budget_ccw * budget_ccw) / slip_scale, (f_t2 - budget_cw * budget_cw) / slip_scale], axis=-1)
    tip_reach = cups.footprint_radius * f_z
    tip_smooth = (jnp.sum(m_t * m_t, axis=-1) - tip_reach * tip_reach) / (2.0 * ms * ms)
    return ContactMargins(lift, slip, tip, twist, sides, tip_smooth)


def optimiser_rows(m: ContactMargins) -> tuple:
    """The rows an optimiser holds <= 0 for the four conditions, smooth where the margins have
    kinks (``ContactMargins.slip_sides``, ``tip_smooth``), group by group: (lift [..., k], slip
    [..., 2k] (every cup's first sense of the twist, then every cup's second), tip [..., k],
    twist [..., k])."""
    slip = jnp.concatenate([m.slip_sides[..., 0], m.slip_sides[..., 1]], axis=-1)
    return m.lift, slip, m.tip_smooth, m.twist


def margins_at(robot: Robot, cups: Cup, q, qd, qdd, eps: float = 1e-6, slip_twist_coupling=1.0) -> ContactMargins:
    """Contact margins of every cup at one state."""
    return contact_margins(contact_wrenches_tray(robot, cups, q, qd, qdd), cups, eps, slip_twist_coupling)

