"""The optimal control problem of the waiter motion (docs/formulation.md).

Time is normalised: tau = t / t_e in [0, 1], N intervals of length 1/N. With primes for
tau-derivatives the state is y = (q, q', q'') = (q, t_e qd, t_e^2 qdd) and the control is
v = q''' = t_e^3 u (piecewise constant). In these variables the triple integrator is linear and
independent of t_e, so the free final time only enters the constraints and the objective;
t_e is carried as a constant extra state, s = (y, t_e), which keeps the problem stage-wise.

Shapes (fixed for the whole module; n joints, k cups):
  s  [N+1, 3n+1]  node states (q, q', q'', t_e)
  v  [N, n]       jerk in normalised time per interval
  node constraints    [N+1, 8n+4k(+B O)] (q_max, q_min, qd+, qd-, qdd+, qdd-, tau+, tau-, lift, slip, tip, twist,
                      and with obstacles the clearance of B body capsules from O obstacles,
                      3 B O rows: at the node and half an interval before and after it), in the
                      groups of ``NODE_ROW_FAMILIES`` (``constraint_layout``)
  interval constraints [N, 2n]       (jerk +, jerk -)
  terminal residual   [3n]           y_N - (qe, 0, 0), normalised
All constraints are normalised and hold where <= 0 (limits: value / limit - 1; cups: the
margins of dynamics/contact.py).

Objective: J = t_e + k sum_k h u_k^T u_k = t_e + (k / N) sum_k |v_k|^2 / t_e^5.
"""

from __future__ import annotations

from typing import Any, Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .dynamics.clearance import CLEARANCE_SCALE, clearance_names, node_clearance_rows
from .dynamics.contact import contact_margins, optimiser_rows
from .dynamics.inverse_dynamics import _link_spatial_inertias, backward_pass, cup_wrenches_from_motion, motor_torques
from .dynamics.kinematics import link_motion
from .dynamics.newton_euler import rnea_with_cups
from .layout import ConstraintLayout, RowGroup
from .scenario.scenario import Scenario

POSITION_GROUPS = ("q_max", "q_min")
"""The joint position rows: they do not depend on the final time (no start margin there)."""
NODE_GROUPS = POSITION_GROUPS + ("qd_pos", "qd_neg", "qdd_pos", "qdd_neg", "tau_pos", "tau_neg")
"""The joint groups of node rows (one row per joint each), in row order."""
CUP_GROUPS = ("lift", "slip", "tip", "twist")
CLEARANCE_GROUP = "clearance"
"""The node rows of the distance to the obstacles (``dynamics/clearance.py``), last, only in a
scenario with obstacles."""


def _inv(limit):
    """1 / limit, 0 where the limit is infinite."""
    return jnp.where(jnp.isfinite(limit), 1.0 / jnp.where(jnp.isfinite(limit), limit, 1.0), 0.0)


def n_dof(scenario: Scenario) -> int:
    """Degrees of freedom of the OCP: n joints (point to point) or 1 (path following, where
    the joints move on the straight line q = q0 + sigma (qe - q0) and sigma is the state)."""
    return 1 if scenario.path_following else scenario.robot.n_joints


def control_scale(scenario: Scenario):
    """[m] typical jerk of each OCP degree of freedom (for damping and scaled residuals)."""
    u = jnp.where(jnp.isfinite(scenario.robot.qddd_max), scenario.robot.qddd_max, 1e3)
    if not scenario.path_following:
        return u
    dq = jnp.abs(scenario.qe - scenario.q0)
    return jnp.reshape(jnp.min(u / jnp.maximum(dq, 1e-9)), (1,))


def joint_physical(scenario: Scenario, s) -> "Physical":
    """Joint-space (q, qd, qdd, t_e) of a node state (either formulation)."""
    m = n_dof(scenario)
    ph = physical(s, m)
    if not scenario.path_following:
        return ph
    dq = scenario.qe - scenario.q0
    return Physical(scenario.q0 + ph.q[0] * dq, ph.qd[0] * dq, ph.qdd[0] * dq, ph.t_e)


def integrator_matrices(n: int, N: int, dtype=jnp.float64):
    """(A [3n+1, 3n+1], B [3n+1, n]): exact step of the normalised triple integrator, t_e constant."""
    d = 1.0 / N
    eye = jnp.eye(n, dtype=dtype)
    z = jnp.zeros((n, n), dtype=dtype)
    a = jnp.block([[eye, d * eye, d * d / 2 * eye], [z, eye, d * eye], [z, z, eye]])
    a = jnp.pad(a, ((0, 1), (0, 1)))
    a = a.at[-1, -1].set(1.0)
    b = jnp.concatenate([d**3 / 6 * eye, d * d / 2 * eye, d * eye, jnp.zeros((1, n), dtype=dtype)])
    return a, b


def interpolate(s, v, theta, N: int):
    """State at fraction theta in [0, 1] of an interval that starts at s with control v
    (exact polynomial)."""
    n = v.shape[-1]
    d = theta / N
    q, qp, qpp, te = s[:n], s[n : 2 * n], s[2 * n : 3 * n], s[3 * n :]
    return jnp.concatenate(
        [q + d * qp + d * d / 2 * qpp + d**3 / 6 * v, qp + d * qpp + d * d / 2 * v, qpp + d * v, te]
    )


class Physical(NamedTuple):
    """Joint trajectory quantities in physical time at one node."""

    q: Any
    qd: Any
    qdd: Any
    t_e: Any


def physical(s, n: int) -> Physical:
    """(q, qd, qdd, t_e) from a normalised node state s [3n+1]."""
    te = s[3 * n]
    return Physical(s[:n], s[n : 2 * n] / te, s[2 * n : 3 * n] / (te * te), te)


NEWTON_EULER_FORMS = ("components", "arrays")
"""How the OCP evaluates the Newton-Euler pass (same numbers, different programs):
'components' (``dynamics/newton_euler.py``: the solver's default, its Jacobians and Hessians at
the nodes are 3x faster) or 'arrays' (``dynamics/inverse_dynamics.py``: the sensitivity rule
uses it, whose third-order program from the component form needs over 16 GB to compile)."""


def torques_and_wrenches(scenario: Scenario, q, qd, qdd, newton_euler: str = "components"):
    """Motor torques [n] (cups rigidly attached) and cup wrenches [k, 6] in the tray frame,
    sharing one Newton-Euler pass; ``newton_euler`` picks its form (``NEWTON_EULER_FORMS``)."""
    robot, cups = scenario.robot, scenario.cups
    if newton_euler == "components":
        tau, wrench = rnea_with_cups(robot, cups if scenario.n_cups else None, q, qd, qdd)
        return motor_torques(robot, tau, qd, qdd), wrench
    if newton_euler != "arrays":
        raise ValueError(f"newton_euler={newton_euler!r}: expected one of {NEWTON_EULER_FORMS}")
    g6 = jnp.concatenate([jnp.zeros(3), -robot.gravity])
    lm = link_motion(robot, q, qd, qdd, base_acc=g6)
    inert = _link_spatial_inertias(robot, lm.poses, cups if scenario.n_cups else None)
    tau = motor_torques(robot, backward_pass(robot, lm, inert), qd, qdd)
    if not scenario.n_cups:
        return tau, jnp.zeros((0, 6), dtype=tau.dtype)
    force, moment, rt = cup_wrenches_from_motion(robot, lm, cups)
    return tau, jnp.concatenate([force @ rt, moment @ rt], axis=-1)


class TimeScaling(NamedTuple):
    """A normalised path's Newton-Euler terms, from which its node constraints at any final time
    follow without a further Newton-Euler pass (``time_scaling``)."""

    s1: Any  # [N+1, 3n+1] the path's node states (t_e column ignored)
    tau_g: Any  # [N+1, n] rigid-body torques at rest (gravity)
    tau_k: Any  # [N+1, n] rigid-body torques at t_e = 1, less tau_g (inertia, Coriolis)
    wrench_g: Any  # [N+1, k, 6] cup wrenches at rest (tray frame)
    wrench_k: Any  # [N+1, k, 6] cup wrenches at t_e = 1, less wrench_g


def time_scaling(scenario: Scenario, s1) -> TimeScaling:
    """Two Newton-Euler passes per node of the normalised path ``s1`` [N+1, 3n+1]: run in final
    time t_e, its rigid-body torques and cup wrenches are G(q) + K(q, q', q'') / t_e^2 (gravity,
    and inertia plus Coriolis terms, quadratic in the speed), so they are evaluated once at rest
    and once at t_e = 1 (``time_scaled_node_constraints``)."""
    cups = scenario.cups if scenario.n_cups else None
    m = n_dof(scenario)
    ph1 = jax.vmap(lambda x: joint_physical(scenario, x.at[3 * m].set(1.0)))(s1)
    zero = jnp.zeros_like(ph1.qd)
    qs, qds, qdds = (jnp.concatenate(p) for p in ((ph1.q, ph1.q), (ph1.qd, zero), (ph1.qdd, zero)))
    tau_all, wrench_all = jax.vmap(lambda q, qd, qdd: rnea_with_cups(scenario.robot, cups, q, qd, qdd))(qs, qds, qdds)
    k = s1.shape[0]
    return TimeScaling(s1, tau_all[k:], tau_all[:k] - tau_all[k:], wrench_all[k:], wrench_all[:k] - wrench_all[k:])


def time_scaled_node_constraints(scenario: Scenario, ts: TimeScaling, t_e):
    """Node constraints [N+1, 8n+4k] of the path of ``ts`` run in final time t_e [], with the
    armature and friction added at that speed: equal to ``node_constraints`` on the slowed path
    (tests/test_problem.py), without its Newton-Euler pass."""
    m = n_dof(scenario)
    ph = jax.vmap(lambda x: joint_physical(scenario, x))(ts.s1.at[:, 3 * m].set(t_e))
    inv2 = 1.0 / (t_e * t_e)
    tau = jax.vmap(lambda tr, qd, qdd: motor_torques(scenario.robot, tr, qd, qdd))(ts.tau_g + inv2 * ts.tau_k, ph.qd, ph.qdd)
    return jax.vmap(lambda p, tt, ww: node_constraints_from(scenario, p, tt, ww))(ph, tau, ts.wrench_g + inv2 * ts.wrench_k)


def node_constraints(scenario: Scenario, s, newton_euler: str = "components"):
    """[8n + 4k] normalised node constraints at node state s [3n+1] (see module doc);
    ``newton_euler``: the form of the dynamics (``NEWTON_EULER_FORMS``)."""
    ph = joint_physical(scenario, s)
    tau, wrench = torques_and_wrenches(scenario, ph.q, ph.qd, ph.qdd, newton_euler)
    return node_constraints_from(scenario, ph, tau, wrench)


def node_constraints_from(scenario: Scenario, ph: Physical, tau, wrench):
    """The node constraint rows (``constraint_layout``) from the joint motion ``ph``, the motor
    torques ``tau`` [n] and the cup wrenches ``wrench`` [k, 6] (tray frame) of
    ``torques_and_wrenches``: cheap, so that derivatives can treat the Newton-Euler part
    separately (``solver/ip.py``)."""
    parts = []
    for fam in NODE_ROW_FAMILIES:
        if fam.present(scenario):
            parts += list(fam.rows(scenario, ph, tau, wrench))
    return jnp.concatenate(parts)


def interval_constraints(scenario: Scenario, s, v):
    """[2n] normalised jerk constraints of an interval: u = v / t_e^3."""
    m = n_dof(scenario)
    te = s[3 * m]
    u = v if not scenario.path_following else v[0] * (scenario.qe - scenario.q0)
    su = u / te**3 * _inv(scenario.robot.qddd_max)
    return jnp.concatenate([su - 1.0, -su - 1.0])


def goal_state(scenario: Scenario):
    """[3m] (qe, 0, 0), or (1, 0, 0) for path following."""
    m = n_dof(scenario)
    end = jnp.ones(1, dtype=scenario.qe.dtype) if scenario.path_following else scenario.qe
    return jnp.concatenate([end, jnp.zeros(2 * m, dtype=scenario.qe.dtype)])


def start_state(scenario: Scenario):
    """[3m] (q0, 0, 0), or (0, 0, 0) for path following."""
    m = n_dof(scenario)
    start = jnp.zeros(1, dtype=scenario.q0.dtype) if scenario.path_following else scenario.q0
    return jnp.concatenate([start, jnp.zeros(2 * m, dtype=scenario.q0.dtype)])


def terminal_scale(scenario: Scenario, t_e):
    """[3n] scale of the terminal residual: rad, t_e qd_max, t_e^2 qdd_max (finite fallbacks)."""
    robot = scenario.robot
    if scenario.path_following:
        one = jnp.ones(1, dtype=robot.qd_max.dtype)
        return jnp.concatenate([one, t_e * one, t_e * t_e * one])
    qd = jnp.where(jnp.isfinite(robot.qd_max), robot.qd_max, 10.0)
    qdd = jnp.where(jnp.isfinite(robot.qdd_max), robot.qdd_max, 100.0)
    return jnp.concatenate([jnp.ones_like(qd), t_e * qd, t_e * t_e * qdd])


def terminal_residual(scenario: Scenario, s_N):
    """[3n] normalised y_N - (qe, 0, 0): an equality constraint."""
    m = n_dof(scenario)
    return (s_N[: 3 * m] - goal_state(scenario)) / terminal_scale(scenario, s_N[3 * m])


def smoothing_residual(scenario: Scenario, s, v):
    """[n] residual r with |r|^2 = (k / N) |v|^2 / t_e^5: the jerk term of one interval."""
    m = n_dof(scenario)
    te = s[3 * m]
    u = v if not scenario.path_following else v[0] * (scenario.qe - scenario.q0)
    return jnp.sqrt(scenario.k / scenario.N) * u / te**2.5


def objective(scenario: Scenario, S, V):
    """J = t_e + (k / N) sum |v|^2 / t_e^5 for node states S [N+1, 3n+1] and controls V [N, n]."""
    m = n_dof(scenario)
    r = jax.vmap(lambda s, v: smoothing_residual(scenario, s, v))(S[:-1], V)
    return S[0, 3 * m] + jnp.sum(r * r)


class NodeRowFamily(NamedTuple):
    """Groups of node constraint rows computed together (one row per member of each group)."""

    groups: tuple
    """(name, unit) of each group, in row order."""
    present: Callable
    """present(scenario) -> bool: whether the scenario has these rows."""
    members: Callable
    """members(scenario) -> list of str: the member of each row of one group (joint, cup, ...), the
    same for every group, or a dict group name -> its list."""
    rows: Callable
    """rows(scenario, ph, tau [n], wrench [k, 6]) -> one normalised row array per group (<= 0 holds)."""
    newton_euler: bool = False
    """Whether the rows depend on the Newton-Euler pass (torques, wrenches): the solver gives
    their curvature its own treatment (``solver/ip.py``)."""


def _limit_rows(scenario, ph, tau, wrench):
    robot = scenario.robot
    rng = jnp.where(jnp.isfinite(robot.q_max - robot.q_min), robot.q_max - robot.q_min, 1.0)
    q_hi = jnp.where(jnp.isfinite(robot.q_max), (ph.q - robot.q_max) / rng, -1.0)
    q_lo = jnp.where(jnp.isfinite(robot.q_min), (robot.q_min - ph.q) / rng, -1.0)
    return q_hi, q_lo


def _motion_rows(scenario, ph, tau, wrench):
    sd = ph.qd * _inv(scenario.robot.qd_max)
    sa = ph.qdd * _inv(scenario.robot.qdd_max)
    return sd - 1.0, -sd - 1.0, sa - 1.0, -sa - 1.0


def _torque_rows(scenario, ph, tau, wrench):
    st = tau * _inv(scenario.robot.tau_max)
    return st - 1.0, -st - 1.0


def _cup_rows(scenario, ph, tau, wrench):
    return optimiser_rows(contact_margins(wrench, scenario.cups, slip_twist_coupling=scenario.slip_twist_coupling))


def _cup_members(scenario):
    """Members of the cup groups: one row per cup, two for slip (the two senses of the twist,
    ``ContactMargins.slip_sides``: ``cup`` and ``cup/cw``)."""
    cups = list(scenario.cup_names)
    return {g: cups + [f"{c}/cw" for c in cups] if g == "slip" else cups for g in CUP_GROUPS}


def _clearance_rows(scenario, ph, tau, wrench):
    return (node_clearance_rows(scenario, ph.q, ph.qd, ph.qdd, ph.t_e),)


def _joints(scenario):
    return list(scenario.robot.joint_names)


NODE_ROW_FAMILIES = (
    NodeRowFamily(tuple(zip(POSITION_GROUPS, ("joint range",) * 2)), lambda s: True, _joints, _limit_rows),
    NodeRowFamily(tuple(zip(NODE_GROUPS[2:6], ("qd_max", "qd_max", "qdd_max", "qdd_max"))), lambda s: True, _joints, _motion_rows),
    NodeRowFamily(tuple(zip(NODE_GROUPS[6:8], ("tau_max",) * 2)), lambda s: True, _joints, _torque_rows, True),
    NodeRowFamily(tuple(zip(CUP_GROUPS, ("m g", "m g", "m g r0", "m g r0"))),
                  lambda s: s.n_cups > 0, _cup_members, _cup_rows, True),
    NodeRowFamily(((CLEARANCE_GROUP, f"{CLEARANCE_SCALE} m"),), lambda s: s.obstacles is not None,
                  lambda s: [nm.partition(":")[2] for nm in clearance_names(s)], _clearance_rows),
)
"""The node constraint rows, family by family, in row order (module doc): a new group of node
rows is a new entry here; the layout, the names and every consumer follow from it."""


def constraint_layout(scenario: Scenario, extra_names=()) -> ConstraintLayout:
    """The ``ConstraintLayout`` of the node constraint rows of ``scenario``, followed by the rows
    named ``extra_names`` (nonlinear stage dynamics' own node rows, ``group:member``)."""
    groups, at = [], 0
    for fam in NODE_ROW_FAMILIES:
        if not fam.present(scenario):
            continue
        fam_members = fam.members(scenario)
        for name, unit in fam.groups:
            members = tuple(fam_members[name] if isinstance(fam_members, dict) else fam_members)
            groups.append(RowGroup(name, tuple(range(at, at + len(members))), members, unit))
            at += len(members)
    layout = ConstraintLayout(tuple(groups))
    return layout.extended(extra_names) if len(extra_names) else layout


def repeated_rows(scenario: Scenario):
    """[m] bool (traced): the node rows that repeat another row, which an active-set system must
    leave out: the slip rows' second sense of the twist (``slip:<cup>/cw``) when
    ``slip_twist_coupling`` = 0, where both senses are the paper's one slip condition."""
    layout = constraint_layout(scenario)
    mask = np.zeros(layout.size, dtype=bool)
    if scenario.n_cups:
        mask[[layout.row("slip", f"{c}/cw") for c in scenario.cup_names]] = True
    return jnp.asarray(mask) & (jnp.asarray(scenario.slip_twist_coupling) == 0.0)


def newton_euler_rows(scenario: Scenario) -> slice:
    """The node rows that depend on the Newton-Euler pass (``NodeRowFamily.newton_euler``: the
    torque and the cup rows), contiguous."""
    layout = constraint_layout(scenario)
    names = [g for fam in NODE_ROW_FAMILIES if fam.newton_euler and fam.present(scenario) for g, _ in fam.groups]
    idx = layout.indices(*names)
    if idx.size and not np.array_equal(idx, np.arange(idx[0], idx[-1] + 1)):
        raise ValueError("the Newton-Euler node rows must be contiguous (order of problem.NODE_ROW_FAMILIES)")
    return slice(int(idx[0]), int(idx[-1]) + 1) if idx.size else slice(0, 0)


def constraint_names(scenario: Scenario) -> list[str]:
    """Names of the node constraint rows (group:joint, group:cup, clearance:body/obstacle)."""
    return list(constraint_layout(scenario).names)
