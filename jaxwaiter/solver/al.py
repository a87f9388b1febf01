"""Augmented-Lagrangian multiple-shooting solver with a Riccati-structured Newton inner loop.

Outer loop: multiplier and penalty updates (Hestenes-Powell-Rockafellar). Inner loop: Newton
steps on the augmented Lagrangian (merit) with the exact stage-wise Hessian from autodiff
(per node / interval, so the block structure is kept), regularised Levenberg-Marquardt style,
solved by a Riccati recursion over the N stages with t_e carried as a constant state, and a
parallel backtracking line search. Everything runs inside one ``jax.jit``; numbers are traced,
the structure (n, k, N) and the options are static.

Shapes as in ``jaxwaiter.problem``: S [N+1, ns] (ns = 3n+1), V [N, n].
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from ..problem import (
    control_scale,
    integrator_matrices,
    interval_constraints,
    n_dof,
    node_constraints,
    objective,
    smoothing_residual,
    start_state,
    terminal_residual,
)
from ..scenario.scenario import Scenario
from .integrator import rollout
from .kkt import constraints, defects, kkt_residual, violation
from .options import SolverOptions
from .polish import polish
from .riccati import QuadraticModel
from .riccati_parallel import riccati_functions
from .status import Status
from .types import Multipliers, SolverState


def _ineq_psi(c, lam, rho):
    return (jnp.square(jnp.maximum(0.0, lam + rho * c)) - lam * lam) / (2.0 * rho)


def merit(scen: Scenario, s, v, lam: Multipliers, rho):
    """Augmented Lagrangian (without the defect penalty)."""
    c = constraints(scen, s, v)
    val = objective(scen, s, v)
    val = val + jnp.sum(_ineq_psi(c.node, lam.node, rho)) + jnp.sum(_ineq_psi(c.interval, lam.interval, rho))
    val = val + jnp.sum(lam.terminal * c.terminal) + 0.5 * rho * jnp.sum(c.terminal * c.terminal)
    return val


def _grad_hess(f):
    """x, aux -> (Hessian, gradient) of f(x, aux) from one forward-over-reverse pass."""

    def g(x, aux):
        gr = jax.grad(f)(x, aux)
        return gr, gr

    return jax.jacfwd(g, has_aux=True)


def _gauss_newton_ineq(cfun, x, lam, rho):
    """(Hessian, gradient) of sum psi(c(x)) with the constraints' curvature dropped."""
    c = cfun(x)
    jac = jax.jacfwd(cfun)(x)
    mult = jnp.maximum(0.0, lam + rho * c)
    active = (mult > 0.0).astype(x.dtype)
    return rho * (jac.T * active[None, :]) @ jac, jac.T @ mult


def quadratic_model(scen: Scenario, s, v, lam: Multipliers, rho, hessian: str = "gauss_newton") -> QuadraticModel:
    """Exact stage-wise gradient and Hessian of the merit (autodiff per node and interval)."""
    n = n_dof(scen)
    ns = 3 * n + 1

    def node_merit(x, ln):
        return jnp.sum(_ineq_psi(node_constraints(scen, x), ln, rho))

    def interval_merit(xu, li):
        x, u = xu[:ns], xu[ns:]
        r = smoothing_residual(scen, x, u)
        return jnp.sum(r * r) + jnp.sum(_ineq_psi(interval_constraints(scen, x, u), li, rho))

    def terminal_merit(x):
        c = terminal_residual(scen, x)
        return jnp.sum(lam.terminal * c) + 0.5 * rho * jnp.sum(c * c)

    xu = jnp.concatenate([s[:-1], v], axis=1)
    if hessian == "exact":
        h_node, g_node = jax.vmap(_grad_hess(node_merit))(s, lam.node)
        h_int, g_int = jax.vmap(_grad_hess(interval_merit))(xu, lam.interval)
        h_term, g_term = _grad_hess(lambda x, _: terminal_merit(x))(s[-1], None)
    else:
        h_node, g_node = jax.vmap(lambda x, l: _gauss_newton_ineq(lambda y: node_constraints(scen, y), x, l, rho))(s, lam.node)

        def int_res(y):
            return smoothing_residual(scen, y[:ns], y[ns:])

        def int_gn(y, l):
            h1, g1 = _gauss_newton_ineq(lambda z: interval_constraints(scen, z[:ns], z[ns:]), y, l, rho)
            r, jr = int_res(y), jax.jacfwd(int_res)(y)
            return h1 + 2.0 * jr.T @ jr, g1 + 2.0 * jr.T @ r

        h_int, g_int = jax.vmap(int_gn)(xu, lam.interval)
        ct, jt = terminal_residual(scen, s[-1]), jax.jacfwd(lambda y: terminal_residual(scen, y))(s[-1])
        h_term, g_term = rho * jt.T @ jt, jt.T @ (lam.terminal + rho * ct)

    h_ss = h_node.at[:-1].add(h_int[:, :ns, :ns]).at[-1].add(h_term)
    g_s = g_node.at[:-1].add(g_int[:, :ns]).at[-1].add(g_term)
    g_s = g_s.at[0, 3 * n].add(1.0)  # the objective's t_e
    return QuadraticModel(h_ss, h_int[:, :ns, ns:], h_int[:, ns:, ns:], g_s, g_int[:, ns:])


def _inner(scen: Scenario, s, v, lam, rho, reg, tol, opts: SolverOptions):
    """Newton iterations on the merit at fixed multipliers and penalty."""
    n = n_dof(scen)
    a, b = integrator_matrices(n, scen.N, dtype=s.dtype)
    alphas = 0.5 ** jnp.arange(opts.n_alpha, dtype=s.dtype)
    y0 = start_state(scen)
    solve_step = riccati_functions(opts.riccati).solve_step
    def total_merit(s_, v_):
        val = merit(scen, s_, v_, lam, rho)
        bad = jnp.min(s_[:, 3 * n]) < opts.t_min
        return jnp.where(bad | ~jnp.isfinite(val), jnp.inf, val)

    def body(carry):
        s_, v_, reg_, it, _, _ = carry
        model = quadratic_model(scen, s_, v_, lam, rho, opts.hessian)
        d = defects(scen, s_, v_)
        te_ = s_[0, 3 * n]
        reg_v = reg_ / jnp.square(te_**3 * control_scale(scen))
        step = solve_step(model, a, b, d, y0 - s_[0, : 3 * n], 3 * n, reg_v, jnp.reshape(reg_ / te_**2, (1,)))
        finite = jnp.all(jnp.isfinite(step.ds)) & jnp.all(jnp.isfinite(step.dv))
        ds = jnp.where(finite, step.ds, 0.0)
        dv = jnp.where(finite, step.dv, 0.0)
        m0 = total_merit(s_, v_)
        _, slope = jax.jvp(lambda x, u: merit(scen, x, u, lam, rho), (s_, v_), (ds, dv))
        # trust region on t_e: one step changes it by at most 30 %
        te = s_[0, 3 * n]
        a_max = jnp.minimum(1.0, 0.3 * te / jnp.maximum(jnp.abs(ds[0, 3 * n]), 1e-300))
        al_try = a_max * alphas
        trial = jax.vmap(lambda al: total_merit(s_ + al * ds, v_ + al * dv))(al_try)
        ok = (trial <= m0 + opts.armijo * al_try * slope) & jnp.isfinite(trial) & finite & (slope < 0)
        idx = jnp.argmax(ok)
        accept = jnp.any(ok)
        al = jnp.where(accept, al_try[idx], 0.0)
        # the normalised dynamics are linear: the step closes the shooting defects; re-project
        # onto them so that round-off does not accumulate over iterations
        s_new, v_new = s_ + al * ds, v_ + al * dv
        s_new = rollout(y0, s_new[0, 3 * n], v_new, scen.N)
        full = accept & (al >= 0.999 * a_max)
        reg_new = jnp.where(full, reg_ / 3.0, jnp.where(accept & (al >= 0.2 * a_max), reg_, reg_ * 10.0))
        reg_new = jnp.clip(reg_new, 1e-10, 1e12)
        decrement = -slope
        if opts.verbose >= 2:
            jax.debug.callback(lambda *a: print("    inner", *[f"{float(x):.3e}" for x in a], flush=True), it, m0, al, a_max, decrement, s_[0, 3 * n], ds[0, 3 * n], trial[0]-m0, slope*al_try[0])
        conv = (accept & (decrement <= tol * jnp.maximum(1.0, jnp.abs(m0)))) | (reg_new >= 1e12)
        return s_new, v_new, reg_new, it + 1, conv, decrement

    def cond(carry):
        return (carry[3] < opts.al.max_inner) & ~carry[4]

    init = (s, v, reg, jnp.zeros((), jnp.int32), jnp.zeros((), bool), jnp.asarray(jnp.inf, s.dtype))
    s, v, reg, it, _, _ = jax.lax.while_loop(cond, body, init)
    return s, v, reg, it


def _maybe_polish(scen: Scenario, st: SolverState, opts: SolverOptions) -> SolverState:
    """Hand the iterate to the active-set Newton polish (``polish.py``) when the loop ends here
    (done or out of outer iterations); the polished iterate is never worse than the one it
    started from."""
    if opts.al.polish_steps <= 0:
        return st

    last = st.done | (st.outer >= opts.al.max_outer)
    broken = (st.status == int(Status.NAN)) | (st.status == int(Status.INFEASIBLE))
    attempt = ~broken & last

    def polished(st_):
        p = polish(scen, st_, opts)
        conv = p.status == int(Status.CONVERGED)
        take = conv | last
        p = p._replace(done=st_.done | conv)
        return jax.tree_util.tree_map(lambda a_, b_: jnp.where(take, a_, b_), p, st_)

    return jax.lax.cond(attempt, polished, lambda st_: st_, st)


def run(scen: Scenario, s0, v0, lam0: Multipliers, rho0, opts: SolverOptions) -> SolverState:
    """The outer augmented-Lagrangian loop from the iterate (s0, v0): ``al_start``, then
    ``al_iterations`` up to ``opts.al.max_outer`` (a host loop may run it in chunks instead)."""
    return al_iterations(scen, al_start(scen, s0, v0, lam0, rho0, opts), opts.al.max_outer, opts)


def al_start(scen: Scenario, s0, v0, lam0: Multipliers, rho0, opts: SolverOptions) -> SolverState:
    """The outer loop's state before its first iteration."""
    c0 = constraints(scen, s0, v0)
    return SolverState(
        s=s0,
        v=v0,
        lam=lam0,
        rho=jnp.asarray(rho0, s0.dtype),
        reg=jnp.asarray(opts.al.reg_init, s0.dtype),
        outer=jnp.zeros((), jnp.int32),
        inner_total=jnp.zeros((), jnp.int32),
        violation=violation(c0),
        kkt=jnp.asarray(jnp.inf, s0.dtype),
        status=jnp.asarray(int(Status.MAX_ITERATIONS), jnp.int32),
        done=jnp.zeros((), bool),
        stall=jnp.zeros((), jnp.int32),
        still=jnp.zeros((), jnp.int32),
    )


def al_iterations(scen: Scenario, state: SolverState, stop_at, opts: SolverOptions) -> SolverState:
    """Outer iterations from ``state`` until it is done, ``opts.al.max_outer`` is reached, or the
    outer count reaches ``stop_at`` ([] int, traced: one program serves every chunk length)."""
    n = n_dof(scen)

    def body(st: SolverState) -> SolverState:
        tol_in = jnp.maximum(opts.al.tol_inner * jnp.minimum(1.0, st.violation), 0.01 * opts.tol_kkt)
        s, v, reg, it = _inner(scen, st.s, st.v, st.lam, st.rho, st.reg, tol_in, opts)
        c = constraints(scen, s, v)
        viol = violation(c)
        lam = Multipliers(
            jnp.maximum(0.0, st.lam.node + st.rho * c.node),
            jnp.maximum(0.0, st.lam.interval + st.rho * c.interval),
            st.lam.terminal + st.rho * c.terminal,
        )
        stat, comp = kkt_residual(scen, s, v, lam)
        kkt = jnp.maximum(stat, comp)
        finite = jnp.all(jnp.isfinite(s)) & jnp.all(jnp.isfinite(v)) & jnp.isfinite(viol) & jnp.isfinite(kkt)
        converged = finite & (viol <= opts.tol_feas) & (kkt <= opts.tol_kkt)
        grow = viol > 0.25 * st.violation
        rho = jnp.where(grow & (viol > opts.tol_feas), jnp.minimum(st.rho * opts.al.rho_factor, opts.al.rho_max), st.rho)
        at_cap = st.rho >= opts.al.rho_max
        stall = jnp.where(at_cap & (viol > 0.5 * st.violation) & (viol > opts.al.infeasible_violation), st.stall + 1, 0)
        infeasible = stall >= 3
        te_old, te_new = st.s[0, 3 * n], s[0, 3 * n]
        still = jnp.where(
            (jnp.abs(te_new - te_old) <= opts.al.stall_rtol * te_old) & (viol <= opts.tol_feas) & (kkt <= opts.al.acceptable_kkt),
            st.still + 1,
            0,
        )
        acceptable = (still >= 3) & ~converged
        status = jnp.where(
            ~finite,
            int(Status.NAN),
            jnp.where(
                converged,
                int(Status.CONVERGED),
                jnp.where(infeasible, int(Status.INFEASIBLE), jnp.where(acceptable, int(Status.ACCEPTABLE), int(Status.MAX_ITERATIONS))),
            ),
        )
        new = SolverState(
            s=s, v=v, lam=lam, rho=rho, reg=reg, outer=st.outer + 1,
            inner_total=st.inner_total + it, violation=viol, kkt=kkt, status=status.astype(jnp.int32),
            done=converged | infeasible | acceptable | ~finite, stall=stall, still=still,
        )
        # on NaN keep the last finite iterate
        new = jax.tree_util.tree_map(
            lambda a_, b_: jnp.where(finite, a_, b_), new, st._replace(status=status.astype(jnp.int32), done=jnp.ones((), bool))
        )
        return _maybe_polish(scen, new, opts)

    def cond(st):
        return (st.outer < jnp.minimum(opts.al.max_outer, stop_at)) & ~st.done

    return jax.lax.while_loop(cond, body, state)
