"""Solver options: an immutable, hashable config (a static argument of the compiled solver)."""

from __future__ import annotations

import dataclasses

RICCATI = ("sequential", "parallel")


@dataclasses.dataclass(frozen=True)
class SolverOptions:
    """Options of the augmented-Lagrangian multiple-shooting solver (every field has a default)."""

    max_outer: int = 40
    """Most augmented-Lagrangian (multiplier / penalty) updates."""
    max_inner: int = 60
    """Most Gauss-Newton (Riccati) steps per outer iteration."""
    tol_feas: float = 1e-6
    """Largest normalised constraint violation accepted as converged."""
    tol_kkt: float = 1e-6
    """Largest scaled stationarity residual of the Lagrangian accepted as converged."""
    acceptable_kkt: float = 1.0
    """A feasible iterate whose t_e stalled (relative change < stall_rtol for 3 outer
    iterations) with KKT below this stops with status ACCEPTABLE."""
    stall_rtol: float = 1e-7
    """Relative change of t_e per outer iteration that counts as stalled."""
    tol_inner: float = 1e-3
    """First inner tolerance on the scaled gradient; tightened with the violation."""
    rho_init: float = 100.0
    """Initial penalty parameter."""
    rho_factor: float = 5.0
    """Penalty growth when the violation did not fall enough."""
    rho_max: float = 1e4
    """Largest penalty; at this cap a stalled violation reads as infeasible. Kept moderate on
    purpose: with normalised constraints, larger penalties make the Newton inner problems
    ill-conditioned and stall them (measured on the paper scenario: cap 1e6 stalls 0.6 %
    above the Ipopt optimum, cap 1e4 reaches 0.07 %)."""
    infeasible_violation: float = 1e-3
    """A violation above this that stalls for 3 outer iterations at rho_max reads as infeasible."""
    reg_init: float = 1.0
    """Initial Levenberg-Marquardt damping, in units of the objective per (scaled variable)^2."""
    armijo: float = 1e-4
    """Sufficient-decrease constant of the line search."""
    n_alpha: int = 12
    """Step lengths 1, 1/2, ..., 2^-(n_alpha-1) of the line search ('al': all tried in
    parallel; 'ip': one after another until one is accepted, times the first trial of
    ``ip_tau_linear``)."""
    t_min: float = 1e-3
    """Smallest admissible final time (s)."""
    init_margin: float = 0.1
    """The default initial guess is the quintic profile slowed until every constraint <= -init_margin
    (capped per row by ``init_margin_fraction``)."""
    init_margin_fraction: float = 0.5
    """The start margin of a node row is at most this fraction of the row's slack on the default
    path held at rest (``feasibility.py``): low friction (slip and twist rows at rest near -mu0)
    or a torque limit just above the static load leave a slack below ``init_margin``, and a
    fixed margin would find no start although the problem is feasible; in (0, 1], 1 = the
    fixed margin."""
    fine_factor: int = 10
    """Constraints are also checked on a grid this many times finer than the nodes."""
    polish_steps: int = 10
    """Most primal-dual active-set Newton steps on the KKT conditions after the augmented-
    Lagrangian loop (``polish.py``; it stops early at the KKT point); 0 switches it off."""
    polish_handoff: float = 0.0
    """Normalised violation below which every outer iteration tries the polish; a polish that
    reaches the KKT point ends the solve early (``al._maybe_polish``). 0 (default) polishes
    only once, when the loop ends. Measured on the paper scenario at N = 30: handoff 1e-3 or
    1e-2 cut the outer iterations 13 -> 8 but the Newton steps only 453 -> 440 (the early inner
    loops cost the steps), and the failed polish attempts made the solve 1.7x slower."""
    polish_kappa: float = 1.0
    """Scale of the active-set test lam_i + kappa c_i > 0 of the polish (normalised
    constraints; kappa = rho_max made the steps diverge on the paper scenario, 1 converges
    quadratically)."""
    hessian: str = "exact"
    """Inner Hessian: 'gauss_newton' (rho J^T J on the active set, PSD), 'exact_psd' (exact
    per-node Hessian of the merit, projected onto the PSD cone) or 'exact' (exact, indefinite
    parts handled by the Levenberg-Marquardt damping). The interior point uses the exact
    primal-dual Hessian unless 'gauss_newton' (measured on the paper scenario at N = 30: the
    Gauss-Newton variant does not converge in 200 iterations; exact: 49)."""
    method: str = "ip"
    """'ip': primal-dual interior point (``ip.py``, default); 'al': augmented Lagrangian
    (``al.py``, ten times the Newton steps on the paper scenario, then the active-set polish)."""
    ip_max_iterations: int = 200
    """Most interior-point iterations."""
    ip_mu_init: float = 3e-5
    """Initial barrier parameter of the interior-point method; 3e-5 took the fewest iterations
    over the paper, UR5e and Panda scenarios (measurements: docs/benchmarks.md)."""
    ip_mu_warm: float = 1e-7
    """Initial barrier parameter of a warm start (``init=previous_solution``)."""
    ip_mu_min: float = 1e-12
    """Smallest barrier parameter."""
    ip_kappa_eps: float = 30.0
    """The barrier parameter falls once the barrier problem's error is below this times mu
    (Ipopt: 10); 30 saves an iteration on each built-in scenario, 1000 costs many (docs/benchmarks.md)."""
    ip_kappa_mu: float = 0.2
    """Linear factor of the barrier update mu <- max(mu_min, min(kappa_mu mu, mu^theta))."""
    ip_theta_mu: float = 1.5
    """Superlinear exponent of the barrier update mu <- max(mu_min, min(kappa_mu mu, mu^theta))."""
    ip_rho_terminal: float = 1e6
    """Penalty on the (linear) terminal residual in the interior-point merit."""
    ip_tau_linear: float = 0.95
    """The line search starts at the longest step (<= 1) that keeps every linearised slack
    -c - alpha J d above 1 - this of -c (Ipopt's fraction to the boundary, on the linear model;
    the exact constraints must stay above 1 % of their slack); 0 starts at 1. 0.95 saves about
    a fifth of the iterations against 0 (docs/benchmarks.md)."""
    ip_corrector: bool = True
    """Mehrotra's second-order correction of the complementarity at the same mu (a second
    Riccati back-substitution per damping try, on the same factorization, kept where it is a
    descent direction of the barrier merit); on by default: it saves 10-20 % of the
    iterations (docs/benchmarks.md)."""
    ip_hessian_nodes: float = 0.5
    """Fraction of the nodes whose Newton-Euler curvature (the Hessian of the duals' weighted
    torques and cup wrenches, about half of an iteration's cost) enters the Newton step: those
    with the largest duals of the torque and cup rows; 1 = every node (exact Newton). The
    stopping test is exact whatever this is. 0.5 gave the fastest solves of the built-in
    scenarios; the scan of the fraction is in docs/benchmarks.md."""
    ip_reg_init: float = 0.1
    """Initial Levenberg-Marquardt damping of the interior-point steps (lowered 3x after every
    step taken with the first damping); 0.1 balances the iteration counts of the built-in
    scenarios (docs/benchmarks.md)."""
    ip_reg_min: float = 1e-10
    """Smallest damping of the interior-point steps."""
    ip_short_step: float = 0.0
    """An accepted step shorter than this is retried with 10x the damping (the last damping
    try is kept whatever its length); 0 (off, the default) keeps every accepted step: no value
    helped all built-in scenarios (docs/benchmarks.md)."""
    ip_reg_tries: int = 8
    """Damping increases (x10) tried within one interior-point iteration before it gives up."""
    riccati: str = "sequential"
    """Linear algebra of every Newton step: 'sequential' (the backward Riccati sweep and the
    roll-out as scans over the N stages, ``riccati.py``) or 'parallel' (the same step by
    associative scans, O(log N) sequential depth for O(N ns^3) work, ``riccati_parallel.py``:
    for GPUs, where a scan of N small steps is latency-bound; slower on a CPU)."""
    verbose: int = 0
    """Progress of ``solve``: 0 none; 1 the compile phases and one line per iteration (t_e,
    violation, KKT), printed by the host between calls of the compiled iterations (shown where
    ``jaxwaiter.progress.enabled()``; the programs are those of a quiet solve, cacheable); 2 also
    every inner step, from host callbacks inside the compiled program (for debugging: such a
    program is never stored in the persistent compilation cache)."""

    def __post_init__(self):
        if not 0.0 < self.init_margin_fraction <= 1.0:
            raise ValueError(
                f"SolverOptions.init_margin_fraction = {self.init_margin_fraction!r} is invalid: the largest fraction of a "
                f"row's slack at rest that its start margin may take, in (0, 1] (1 = the fixed init_margin)"
            )
        if self.riccati not in RICCATI:
            raise ValueError(
                f"SolverOptions.riccati = {self.riccati!r} is invalid: one of {RICCATI} (the sequential Riccati "
                f"sweep, or the same step by parallel associative scans)"
            )
        if not 0.0 < self.ip_hessian_nodes <= 1.0:
            raise ValueError(
                f"SolverOptions.ip_hessian_nodes = {self.ip_hessian_nodes!r} is invalid: the fraction of the nodes whose "
                f"Newton-Euler curvature enters the Newton step, in (0, 1] (1 = every node)"
            )
