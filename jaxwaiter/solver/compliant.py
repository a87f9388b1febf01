"""The time-optimal waiter motion of an arm with flexible joints (``dynamics.compliance``).

The interior point (``ip.interior_point``) runs on the stage dynamics of the compliant joints,
with the problem's own rows of the motor motion (joint, speed, acceleration, jerk and torque
limits; the torque rows with the cups as a rigid payload on the tray, the rigid-arm torques of
the motor motion) and the cup conditions evaluated on the link-side tray motion instead of the
motor's, plus the residual vibration row at the goal (``compliance.node_rows``).

It starts from a given motion (say the rigid optimum) or the default initial guess, slowed
down (t_e scaled up) until every row is strictly satisfied on the compliant dynamics.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .._pytree import replace
from .._xla import jit as xla_jit
from ..dynamics import compliance as _compliance
from ..errors import field_error
from ..model.payload import lump_cups
from . import dynamics as stage_dynamics
from .al import Multipliers, violation
from .init import initial_guess
from .ip import interior_point, stage_constraints
from .options import SolverOptions
from .status import Status


def motor_scenario(scenario):
    """``scenario`` with its cups as rigid bodies on the tray (in the torque rows) and no cup
    rows: the problem of the motor motion, to which the link-side cup rows are added."""
    return replace(lump_cups(scenario, range(scenario.n_cups)), compliance=None)


class CompliantResult(NamedTuple):
    """A compliance-aware solve."""

    state: Any
    """The interior point's ``SolverState`` (s [N+1, 5n+2] with the deflection states)."""
    dynamics: Any
    """The ``dynamics.Nonlinear`` of the flexible joints."""
    status: Status
    """The solver's status."""
    t_e: float
    """Final time (s)."""
    violation: float
    """Largest constraint violation of the final iterate (normalised)."""
    start_t_e: float
    """Final time of the (slowed) start."""


_ip = xla_jit(lambda scen, dyn, s0, v0, lam0, opts: interior_point(scen, s0, v0, lam0, 1.0, opts, dyn=dyn), static_argnums=5)


@xla_jit
def _start_rows(scen, dyn, s, v):
    s = stage_dynamics.rollout(dyn, s[0], v)
    c = stage_constraints(scen, s, v, dyn)
    return s, jnp.maximum(jnp.max(c.node), jnp.max(c.interval))


def feasible_start(scenario, dyn, s, v, factor: float = 1.1, tries: int = 40):
    """(s [N+1, 5n+2], v) the motion (s, v) [N+1, 3n+1], [N, n] slowed by factor^i (the least
    i) until every inequality row holds strictly on the compliant dynamics. Slowing stops where
    an RK4 substep would exceed 2 / omega_max (the highest natural frequency at the goal): beyond
    it the deflection's roll-out is no longer accurate."""
    n = scenario.robot.n_joints
    motor = motor_scenario(scenario)
    x0 = stage_dynamics.start_extra(dyn)
    p = dyn.params
    te_max = 2.0 / float(jnp.max(p.omega)) * scenario.N * p.compliance.substeps
    s = jnp.asarray(s)
    worst = None
    for _ in range(tries):
        te = float(s[0, 3 * n])
        if te > te_max:
            break
        full = jnp.concatenate([s, jnp.broadcast_to(x0, (s.shape[0], x0.shape[0]))], axis=1)
        rolled, worst = _start_rows(motor, dyn, full, v)
        if float(worst) < 0.0:
            return rolled, v
        s = s.at[:, 3 * n].multiply(factor)
    raise field_error("start", None, f"a motion that slowing down to at most t_e = {te_max:.3g} s (RK4 step 2 / omega_max at "
                      f"{p.compliance.substeps} substeps and N = {scenario.N}) makes strictly feasible on the compliant "
                      f"dynamics; the largest row stayed {float(worst) if worst is not None else float('nan'):.3g} "
                      "(raise compliance.substeps or N, or relax residual_acc_max)", cls=RuntimeError)


def solve_compliant(scenario, options: SolverOptions | None = None, *, compliance=None, start=None) -> CompliantResult:
    """Solve the waiter problem of ``scenario`` with flexible joints (its ``compliance``
    unless given). ``start``: (s [N+1, 3n+1], v [N, n]) of a motion to start from (slowed down
    as needed), e.g. the rigid optimum's state; default: the default initial guess."""
    comp = compliance if compliance is not None else scenario.compliance
    if comp is None:
        raise field_error("compliance", None, "a [compliance] table in the scenario or a Compliance")
    opts = options or SolverOptions()
    dyn = _compliance.compliant_dynamics(scenario, comp)
    if start is None:
        g = xla_jit(initial_guess)(scenario)
        start = (g.s, g.v)
    s0, v0 = feasible_start(scenario, dyn, *start)
    motor = motor_scenario(scenario)
    c0 = stage_constraints(motor, s0, v0, dyn)
    lam0 = Multipliers(*(jnp.zeros_like(c) for c in c0))
    st = _ip(motor, dyn, s0, v0, lam0, opts)
    n = scenario.robot.n_joints
    viol = float(violation(stage_constraints(motor, st.s, st.v, dyn)))
    return CompliantResult(st, dyn, Status(int(st.status)), float(st.s[0, 3 * n]), viol, float(s0[0, 3 * n]))


def link_rows(result: CompliantResult, n: int):
    """[N+1, 4k+1] the link-side cup rows and the residual row at every node (re-evaluated)."""
    p = result.dynamics.params
    return jax.vmap(lambda x: _compliance.node_rows(x, p))(result.state.s)


def motor_trajectory(result: CompliantResult, n: int) -> dict:
    """The planned motor trajectory: time, q, qd, qdd at the nodes, u per interval (physical)."""
    s, v = np.asarray(result.state.s), np.asarray(result.state.v)
    te = s[0, 3 * n]
    N = v.shape[0]
    return dict(time=np.linspace(0.0, te, N + 1), q=s[:, :n], qd=s[:, n : 2 * n] / te, qdd=s[:, 2 * n : 3 * n] / te**2, u=v / te**3)
