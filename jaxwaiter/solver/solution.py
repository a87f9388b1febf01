"""The ``Solution`` pytree: everything a solve returns."""

from __future__ import annotations

from typing import Any

import numpy as np

from .._pytree import pytree_dataclass, static_field
from ..layout import ConstraintLayout
from .status import MESSAGES, Status


@pytree_dataclass
class Solution:
    """Result of ``jaxwaiter.solve`` (n joints, k cups, N intervals, m node constraints)."""

    status: Any
    """[] int, a ``Status`` code: 0 converged, 1 max iterations, 2 infeasible, 3 NaN, 4 acceptable."""
    t_e: Any
    """[] final time (s)."""
    time: Any
    """[N+1] node times (s)."""
    q: Any
    """[N+1, n] joint positions (rad)."""
    qd: Any
    """[N+1, n] joint speeds (rad/s)."""
    qdd: Any
    """[N+1, n] joint accelerations (rad/s^2)."""
    u: Any
    """[N, n] joint jerks, constant on each interval (rad/s^3)."""
    tau: Any
    """[N+1, n] motor torques with friction, armature and cups (N m)."""
    wrench: Any
    """[N+1, k, 6] force and moment the tray exerts on each cup, tray frame E (N, N m)."""
    node_margins: Any
    """[N+1, m] normalised node constraints (<= 0 holds); rows named by ``constraint_names``, grouped
    by ``layout`` (``margins(group)``)."""
    jerk_margins: Any
    """[N, 2n] normalised jerk constraints (+, -)."""
    terminal_residual: Any
    """[3n] normalised goal residual (q, q', q'')."""
    multipliers: Any
    """``Multipliers`` (node [N+1, m], interval [N, 2n], terminal [3n])."""
    objective: Any
    """[] J = t_e + k sum h u^T u."""
    max_violation: Any
    """[] largest normalised violation at the nodes and of the goal."""
    max_violation_fine: Any
    """[] largest normalised violation on a grid fine_factor times finer (exact interpolation)."""
    kkt: Any
    """[] max(stationarity, complementarity)."""
    stationarity: Any
    """[] scaled gradient of the Lagrangian (dynamics eliminated), by autodiff."""
    complementarity: Any
    """[] max |lambda_i c_i|."""
    outer_iterations: Any
    """[] ``method="al"``: augmented-Lagrangian iterations (multiplier and penalty updates);
    ``method="ip"``: interior-point iterations, i.e. Newton steps taken (equal to
    ``inner_iterations``; the converged iteration's test takes no step)."""
    inner_iterations: Any
    """[] Newton (Riccati) steps in all, over every outer iteration."""
    rho: Any
    """[] final penalty parameter (``method="ip"``: the penalty rho_T of the terminal conditions)."""
    s: Any
    """[N+1, 3n+1] raw normalised node states (for warm starts)."""
    v: Any
    """[N, n] raw normalised controls (for warm starts)."""
    compile_time: Any = None
    """Seconds spent compiling for this call (0 when the cached solver was reused)."""
    solve_time: Any = None
    """Seconds the compiled solve ran (host wall clock)."""
    min_friction: Any = None
    """[k] smallest friction coefficient at which each cup holds by the scenario's contact model:
    the largest over the nodes and the fine grid of the mu its slip and twist conditions need
    (``dynamics.contact.required_friction``); inf if a cup lifts; None where not computed."""
    extra_states: Any = None
    """[N+1, n_extra] the extra states after t_e of nonlinear stage dynamics
    (``solver.dynamics.Nonlinear``) at the nodes; None for the problem's own triple integrator."""
    constraint_names: tuple = static_field(default=())
    """Name of each node-constraint row (group:joint or group:cup)."""
    joint_names: tuple = static_field(default=())
    """Joint names."""
    cup_names: tuple = static_field(default=())
    """Cup names."""
    reason: str = static_field(default="")
    """Extra explanation of the status (e.g. why a problem is infeasible)."""

    @property
    def success(self) -> bool:
        """True only for a converged solve (feasible and KKT-stationary)."""
        return int(self.status) == int(Status.CONVERGED)

    @property
    def message(self) -> str:
        """Readable status."""
        st = Status(int(self.status))
        return MESSAGES[st] + (f" ({self.reason})" if self.reason else "")

    @property
    def layout(self) -> ConstraintLayout:
        """The ``ConstraintLayout`` of ``node_margins`` (groups of rows, from ``constraint_names``)."""
        return ConstraintLayout.from_names(self.constraint_names)

    def margins(self, group: str):
        """[N+1, rows] the node margins of constraint group ``group`` (``layout``; <= 0 holds)."""
        return np.asarray(self.node_margins)[:, self.layout.group(group).rows]

    def worst_margins(self) -> dict[str, float]:
        """Largest node margin of every constraint group, and of the jerk rows (<= 0 holds)."""
        out = self.layout.worst(self.node_margins)
        out["jerk"] = float(np.max(np.asarray(self.jerk_margins)))
        return out

    def active_fractions(self, tol: float = 1e-4) -> dict[str, float]:
        """Fraction of nodes at which each constraint group is active (margin > -tol)."""
        out = self.layout.active_fractions(self.node_margins, tol)
        out["jerk"] = float(np.mean(np.any(np.asarray(self.jerk_margins) > -tol, axis=1)))
        return out
