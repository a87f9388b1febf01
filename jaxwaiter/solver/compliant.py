"""The time-optimal waiter motion of an arm with flexible joints (``dynamics.compliance``).

The problem is the motor motion's (``motor_scenario``: joint, speed, acceleration, jerk and
torque limits, the torque rows with the cups as a rigid payload on the tray) on the stage
dynamics of the compliant joints, whose node rows are the cup conditions of the link-side tray
motion and the residual vibration at the goal (``compliance.node_rows``). It is solved by the
main front end, ``jaxwaiter.solve(..., dynamics=...)`` (``staged.py``): its start (the warm
start or the default initial guess rolled out through the compliant step, slowed down until
strictly inside every row), interior point, post-processing and status.

What is specific here: the RK4 substeps of the deflection, where the ``[compliance]`` table
leaves them open, are chosen from the start's final time (``auto_substeps``), so that the
slowest motion the start may try is still a stable roll-out of the stiffest mode.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import jax
import numpy as np

from .._pytree import replace
from ..dynamics import compliance as _compliance
from ..dynamics.contact import required_friction
from ..dynamics.newton_euler import rnea_with_cups
from ..errors import field_error
from ..model.payload import lump_cups
from .options import SolverOptions
from .solve import solve
from .start import compiled_default_start

STABLE_STEP = 2.5
"""The largest omega_max h of an RK4 substep allowed at the slowest start (RK4 is stable on an
undamped oscillator up to 2 sqrt(2) = 2.83)."""
START_SLOWDOWN = 2.0
"""The most the front end slows a start down (``ip.interior_start_constraints``)."""


def motor_scenario(scenario):
    """``scenario`` with its cups as rigid bodies on the tray (in the torque rows) and no cup
    rows: the problem of the motor motion, to which the link-side cup rows are added."""
    return replace(lump_cups(scenario, range(scenario.n_cups)), compliance=None)


def auto_substeps(omega_max: float, t_e: float, N: int) -> int:
    """The least RK4 substeps per interval with omega_max h <= ``STABLE_STEP`` at the final
    time ``START_SLOWDOWN`` t_e (h = t_e / (N substeps)), at least 4, at most 64."""
    return int(min(64, max(4, math.ceil(START_SLOWDOWN * t_e * omega_max / (STABLE_STEP * N)))))


class CompliantResult(NamedTuple):
    """A compliance-aware solve: the front end's ``Solution`` and the dynamics it ran on."""

    solution: Any
    """``jaxwaiter.Solution`` of the motor motion (``extra_states``: deflection, rate, clock)."""
    dynamics: Any
    """The ``dynamics.Nonlinear`` of the flexible joints (its substeps resolved)."""
    motor: Any
    """The motor scenario the solution belongs to (``motor_scenario``)."""
    min_friction: Any = None
    """[k] the smallest friction coefficient at which each cup holds on the link-side tray at
    every node (the motor scenario's solution has no cups)."""

    @property
    def t_e(self) -> float:
        """Final time (s)."""
        return float(self.solution.t_e)

    @property
    def states(self):
        """[N+1, 5n+2] the node states with the deflection states."""
        return np.concatenate([np.asarray(self.solution.s), np.asarray(self.solution.extra_states)], axis=1)


def compliant_problem(scenario, compliance=None, t_e: float | None = None):
    """(motor scenario, dynamics) of the compliance-aware problem; the substeps (where the
    ``Compliance`` leaves them None) for a start of final time ``t_e`` (s)."""
    comp = compliance if compliance is not None else scenario.compliance
    if comp is None:
        raise field_error("compliance", None, "a [compliance] table in the scenario or a Compliance")
    if comp.substeps is None:
        if t_e is None:
            raise field_error("t_e", None, "the start's final time (s), to choose compliance.substeps")
        omega = float(np.max(_compliance.natural_frequencies(scenario, comp, scenario.qe))) * 2 * np.pi
        comp = replace(comp, substeps=auto_substeps(omega, t_e, scenario.N))
    return motor_scenario(scenario), _compliance.compliant_dynamics(scenario, comp)


def solve_compliant(scenario, options: SolverOptions | None = None, *, compliance=None, init=None) -> CompliantResult:
    """Solve the waiter problem of ``scenario`` with flexible joints (its ``compliance``
    unless given) by ``jaxwaiter.solve`` on the compliant stage dynamics. ``init``: a ``Solution`` of the
    motor scenario (same N) to start from; default: its default guess."""
    opts = options or SolverOptions()
    n = scenario.robot.n_joints
    motor = motor_scenario(scenario)
    te = float(compiled_default_start(motor, opts)[0].warm.s[0, 3 * n])
    if init is not None:
        te = max(te, float(np.asarray(init.s)[0, 3 * n]))
    motor, dyn = compliant_problem(scenario, compliance, te)
    sol = solve(motor, options=opts, init=init, dynamics=dyn)
    states = jax.numpy.asarray(np.concatenate([np.asarray(sol.s), np.asarray(sol.extra_states)], axis=1))
    return CompliantResult(sol, dyn, motor, np.asarray(_link_min_friction(dyn.params, states)))


@jax.jit
def _link_min_friction(p, states):
    """[k] the smallest friction coefficient at which each cup holds on the link-side tray at
    every node (``contact.required_friction`` of the link-side wrenches; states [N+1, 5n+2])."""
    n = (states.shape[1] - 2) // 5

    def at_node(s):
        q_l, qd_l, qdd_l = _compliance.link_state(p, s, n)
        return rnea_with_cups(p.robot, p.cups, q_l, qd_l, qdd_l)[1]

    return jax.numpy.max(required_friction(jax.vmap(at_node)(states), p.cups, p.coupling), axis=0)


def link_rows(result: CompliantResult):
    """[N+1, 4k+1] the link-side cup rows and the residual row at every node (re-evaluated)."""
    p = result.dynamics.params
    return jax.vmap(lambda x: _compliance.node_rows(x, p))(jax.numpy.asarray(result.states))


def motor_trajectory(result: CompliantResult) -> dict:
    """The planned motor trajectory: time, q, qd, qdd at the nodes, u per interval (physical)."""
    sol = result.solution
    return dict(time=np.asarray(sol.time), q=np.asarray(sol.q), qd=np.asarray(sol.qd), qdd=np.asarray(sol.qdd), u=np.asarray(sol.u))
