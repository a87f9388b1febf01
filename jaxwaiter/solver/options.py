"""Solver options: immutable, hashable configs (static arguments of the compiled programs).

``SolverOptions`` holds what every method shares (tolerances, the start, the linear algebra,
progress) and one options class per method: ``ip`` (``InteriorPointOptions``, the default
method) and ``al`` (``AugmentedLagrangianOptions``). Change a nested field with
``SolverOptions().with_ip(max_iterations=500)``. Measurements behind the defaults are in
docs/benchmarks.md.
"""

from __future__ import annotations

import dataclasses
import enum

import numpy as np


class _Choice(str, enum.Enum):
    """A named choice that prints and compares as its value ('ip', 'exact', ...)."""

    def __str__(self) -> str:
        return self.value

    def __repr__(self) -> str:
        return repr(self.value)

    __format__ = str.__format__


class Method(_Choice):
    """The solver method."""

    INTERIOR_POINT = "ip"
    """Primal-dual interior point (``ip.py``)."""
    AUGMENTED_LAGRANGIAN = "al"
    """Augmented Lagrangian with Newton inner loops, then an active-set polish (``al.py``)."""


class Hessian(_Choice):
    """The curvature in each Newton step."""

    EXACT = "exact"
    """The exact stage-wise Hessian of the Lagrangian (interior point) or of the merit
    (augmented Lagrangian), indefinite parts handled by the Levenberg-Marquardt damping."""
    GAUSS_NEWTON = "gauss_newton"
    """The constraints' curvature dropped (positive semidefinite)."""


class Riccati(_Choice):
    """The linear algebra of every Newton step."""

    SEQUENTIAL = "sequential"
    """The backward Riccati sweep and the roll-out as scans over the N stages (``riccati.py``)."""
    PARALLEL = "parallel"
    """The same step by associative scans, O(log N) sequential depth for O(N ns^3) work
    (``riccati_parallel.py``): for GPUs, where a scan of N small steps is latency-bound."""


RICCATI = tuple(r.value for r in Riccati)


def _enum(owner: str, field: str, value, kind: type[enum.Enum]):
    try:
        return kind(value)
    except ValueError:
        valid = ", ".join(repr(k.value) for k in kind)
        raise ValueError(f"{owner}.{field} = {value!r} is invalid: one of {valid}") from None


@dataclasses.dataclass(frozen=True)
class InteriorPointOptions:
    """Options of the primal-dual interior-point method (``ip.py``)."""

    max_iterations: int = 200
    """Most interior-point iterations."""
    mu_init: float = 3e-5
    """Initial barrier parameter."""
    mu_warm: float = 1e-7
    """Initial barrier parameter of a warm start (``init=previous_solution``)."""
    mu_min: float = 1e-12
    """Smallest barrier parameter."""
    kappa_eps: float = 30.0
    """The barrier parameter falls once the barrier problem's error is below this times mu."""
    kappa_mu: float = 0.2
    """Linear factor of the barrier update mu <- max(mu_min, min(kappa_mu mu, mu^theta_mu))."""
    theta_mu: float = 1.5
    """Superlinear exponent of the barrier update."""
    rho_terminal: float = 1e6
    """Penalty on the (linear) terminal residual in the barrier merit."""
    tau_linear: float = 0.95
    """The line search starts at the longest step (<= 1) that keeps every linearised slack
    -c - alpha J d above 1 - this of -c (fraction to the boundary on the linear model; the
    exact constraints must keep 1 % of their slack); 0 starts at 1."""
    corrector: bool = True
    """Mehrotra's second-order correction of the complementarity at the same mu (a second
    back-substitution on the same factorization, kept where it is a descent direction)."""
    hessian_nodes: float = 0.5
    """Fraction of the nodes whose Newton-Euler curvature (the Hessian of the duals' weighted
    torques and cup wrenches) enters the Newton step: those with the largest duals of the
    torque and cup rows; 1 = every node (exact Newton). The stopping test is exact whatever
    this is; a solve that stops short with it below 1 is retried at 1 (``exact_retry``)."""
    exact_retry: bool = True
    """Where a solve with ``hessian_nodes`` < 1 stops without converging (at the iteration cap,
    or where no step is accepted), ``jaxwaiter.solve`` solves again from the same start with the
    curvature at every node (a second program, compiled on first use) and keeps that result if
    it converged; the solution's reason says so. The vectorised paths (``solve_jax`` under
    ``jax.vmap``, sweeps, pools) and nonlinear stage dynamics do not retry."""
    dynamics_curvature: bool = True
    """With ``hessian = 'exact'``, the curvature of nonlinear stage dynamics in the Newton step
    (its step's costate-weighted Hessian and its node rows' dual-weighted Hessian); False:
    Gauss-Newton on those two, the problem's own rows' curvature still exact."""
    reg_init: float = 0.1
    """Initial Levenberg-Marquardt damping (lowered 3x after every step taken with the first
    damping)."""
    reg_min: float = 1e-10
    """Smallest damping."""
    reg_tries: int = 8
    """Damping increases (x10) tried within one iteration before it gives up."""
    slacks: bool | None = None
    """Slack variables w > 0 for the inequality rows (c + w = 0 at a solution, Ipopt's form): the
    iterates may leave the rows' interior while the slacks keep to theirs, and a filter line
    search on (barrier objective, residual |c + w|) accepts the steps. False: the slacks are -c,
    every iterate stays strictly inside the rows, and the line search is Armijo's on the barrier
    merit. None: the slack form for the problem's own dynamics, the strictly feasible form with
    general nonlinear stage dynamics, whose rows may have kinks (say the norms of
    ``ContactMargins``) that the slack form's steps cross badly; the slosh-aware solve, whose
    rows are smooth, asks for the slack form."""

    def __post_init__(self):
        if not 0.0 < self.hessian_nodes <= 1.0:
            raise ValueError(
                f"InteriorPointOptions.hessian_nodes = {self.hessian_nodes!r} is invalid: the fraction of the nodes whose "
                f"Newton-Euler curvature enters the Newton step, in (0, 1] (1 = every node)"
            )
        if self.slacks is not None and not isinstance(self.slacks, (bool, np.bool_)):
            raise ValueError(f"InteriorPointOptions.slacks = {self.slacks!r} is invalid: True (slack form), False (strictly "
                             f"feasible form) or None (the slack form unless the stage dynamics are nonlinear)")
        if int(self.max_iterations) < 0:
            raise ValueError(f"InteriorPointOptions.max_iterations = {self.max_iterations!r} is invalid: an integer >= 0")


@dataclasses.dataclass(frozen=True)
class AugmentedLagrangianOptions:
    """Options of the augmented-Lagrangian method (``al.py``) and its active-set polish
    (``polish.py``)."""

    max_outer: int = 40
    """Most multiplier / penalty updates."""
    max_inner: int = 60
    """Most Newton (Riccati) steps per outer iteration."""
    tol_inner: float = 1e-3
    """First inner tolerance on the scaled gradient; tightened with the violation."""
    acceptable_kkt: float = 1.0
    """A feasible iterate whose t_e stalled (relative change < stall_rtol for 3 outer
    iterations) with KKT below this stops with status ACCEPTABLE."""
    stall_rtol: float = 1e-7
    """Relative change of t_e per outer iteration that counts as stalled."""
    rho_init: float = 100.0
    """Initial penalty parameter."""
    rho_factor: float = 5.0
    """Penalty growth when the violation did not fall enough."""
    rho_max: float = 1e4
    """Largest penalty; at this cap a stalled violation reads as infeasible (with normalised
    constraints, larger penalties make the inner problems ill-conditioned)."""
    infeasible_violation: float = 1e-3
    """A violation above this that stalls for 3 outer iterations at rho_max reads as infeasible."""
    reg_init: float = 1.0
    """Initial Levenberg-Marquardt damping, in units of the objective per (scaled variable)^2."""
    polish_steps: int = 10
    """Most primal-dual active-set Newton steps on the KKT conditions when the outer loop ends
    (it stops early at the KKT point); 0 switches the polish off."""
    polish_kappa: float = 1.0
    """Scale of the polish's active-set test lam_i + kappa c_i > 0 (normalised constraints)."""


@dataclasses.dataclass(frozen=True)
class SolverOptions:
    """Options of ``jaxwaiter.solve`` (every field has a default)."""

    method: Method = Method.INTERIOR_POINT
    """The solver method: 'ip' (interior point, default) or 'al' (augmented Lagrangian)."""
    tol_feas: float = 1e-6
    """Largest normalised constraint violation accepted as converged."""
    tol_kkt: float = 1e-6
    """Largest scaled stationarity residual of the Lagrangian accepted as converged."""
    armijo: float = 1e-4
    """Sufficient-decrease constant of the line search."""
    n_alpha: int = 12
    """Step lengths 1, 1/2, ..., 2^-(n_alpha-1) of the line search ('al': all tried in
    parallel; 'ip': one after another until one is accepted, times the first trial of
    ``ip.tau_linear``)."""
    t_min: float = 1e-3
    """Smallest admissible final time (s)."""
    init_margin: float = 0.1
    """The default initial guess is the quintic profile slowed until every constraint <= -init_margin
    (capped per row by ``init_margin_fraction``)."""
    init_margin_fraction: float = 0.5
    """The start margin of a node row is at most this fraction of the row's slack on the default
    path held at rest (``feasibility.py``): low friction or a torque limit just above the static
    load leave a slack below ``init_margin``; in (0, 1], 1 = the fixed margin."""
    fine_factor: int = 10
    """Constraints are also checked on a grid this many times finer than the nodes."""
    hessian: Hessian = Hessian.EXACT
    """The curvature of the Newton steps (``Hessian``)."""
    riccati: Riccati = Riccati.SEQUENTIAL
    """The linear algebra of every Newton step (``Riccati``; 'parallel' for GPUs, slower on a CPU)."""
    verbose: int = 0
    """Progress of ``solve``: 0 none; 1 the compile phases and one line per iteration (t_e,
    violation, KKT), printed by the host between calls of the compiled iterations (shown where
    ``jaxwaiter.progress.enabled()``; the programs are those of a quiet solve, cacheable); 2 also
    every inner step, from host callbacks inside the compiled program (for debugging: such a
    program is never stored in the persistent compilation cache)."""
    ip: InteriorPointOptions = dataclasses.field(default_factory=InteriorPointOptions)
    """Options of the interior-point method."""
    al: AugmentedLagrangianOptions = dataclasses.field(default_factory=AugmentedLagrangianOptions)
    """Options of the augmented-Lagrangian method."""

    def __post_init__(self):
        object.__setattr__(self, "method", _enum("SolverOptions", "method", self.method, Method))
        object.__setattr__(self, "hessian", _enum("SolverOptions", "hessian", self.hessian, Hessian))
        object.__setattr__(self, "riccati", _enum("SolverOptions", "riccati", self.riccati, Riccati))
        if not 0.0 < self.init_margin_fraction <= 1.0:
            raise ValueError(
                f"SolverOptions.init_margin_fraction = {self.init_margin_fraction!r} is invalid: the largest fraction of a "
                f"row's slack at rest that its start margin may take, in (0, 1] (1 = the fixed init_margin)"
            )
        for name, kind in (("ip", InteriorPointOptions), ("al", AugmentedLagrangianOptions)):
            if not isinstance(getattr(self, name), kind):
                raise ValueError(f"SolverOptions.{name} = {getattr(self, name)!r} is invalid: a {kind.__name__}")

    def with_ip(self, **changes) -> SolverOptions:
        """These options with the interior point's fields ``changes`` replaced."""
        return dataclasses.replace(self, ip=dataclasses.replace(self.ip, **changes))

    def with_al(self, **changes) -> SolverOptions:
        """These options with the augmented Lagrangian's fields ``changes`` replaced."""
        return dataclasses.replace(self, al=dataclasses.replace(self.al, **changes))


__all__ = ["AugmentedLagrangianOptions", "Hessian", "InteriorPointOptions", "Method", "RICCATI", "Riccati", "SolverOptions"]
