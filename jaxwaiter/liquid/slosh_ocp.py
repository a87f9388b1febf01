"""Slosh-aware time-optimal control: the filled cup's first-mode slosh states (``slosh_model``)
join the optimal control problem of ``jaxwaiter.problem``.

Formulation (single shooting for the slosh states): the arm keeps its exact normalised
triple integrator (node states S [N+1, 3n+1] rolled out from the jerks V [N, n] and t_e);
the slosh states Z [N+1, 4] are an explicit, differentiable function of the node trajectory,
obtained by integrating the mechanical model (RK4, ``substeps`` per interval, drive linear
between nodes) under the specific force at the slosh mass. Constraints, all normalised and
<= 0 where they hold:
  - the robot rows of ``node_constraints`` (limits, torques with the liquid as rigid mass),
  - the four contact margins of every cup, the filled cup's wrench plus the slosh reaction,
  - the jerk limits (``interval_constraints``) and the goal (``terminal_residual``, == 0),
  - the free surface at the wall below the rim minus ``margin`` at every node, and after the
    stop: h + G sqrt(|xs|^2 + |xs'|^2 / omega^2) (the free oscillation's amplitude) at t_e.
The decision variables are (V, t_e); the problem is solved with SciPy's SLSQP on JAX
gradients / Jacobians, warm-started from the rigid optimum at the same N. This leaves the
rigid problem and its Riccati solver (``jaxwaiter.solver``) untouched: a defect-based
multiple-shooting formulation with slosh states inside the Riccati recursion would need
stage-wise linearised dynamics there (not done).

Shapes: n joints, k cups, N intervals; W = (V.ravel() / v_scale, t_e / t_ref) [N n + 1].
"""

from __future__ import annotations

import math
import time
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .._pytree import replace
from .._xla import jit as xla_jit
from ..dynamics.contact import contact_margins
from ..problem import (
    control_scale,
    interval_constraints,
    joint_physical,
    n_dof,
    node_constraints,
    objective,
    start_state,
    terminal_residual,
    torques_and_wrenches,
)
from ..solver.init import rollout
from .geometry import PAPER_CUP, ConicalCup
from .slosh_model import SloshModel, cup_model, rim_height, simulate, slosh_wrench
from .trajectory import specific_force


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


class SloshTrajectory(NamedTuple):
    """Slosh states ``z`` [N+1, 4] and drive ``s`` [N+1, 3] along node states S."""

    z: Any
    s: Any


def slosh_along(scen, model: SloshModel, cup_index: int, S, substeps: int = 4) -> SloshTrajectory:
    """Integrate the slosh model along the node trajectory S [N+1, 3n+1]."""
    ph = jax.vmap(lambda x: joint_physical(scen, x))(S)
    xy = scen.cups.position[cup_index]
    r_p = jnp.concatenate([xy, jnp.reshape(jnp.asarray(model.h_slosh, xy.dtype), (1,))])
    s = jax.vmap(lambda q, qd, qdd: specific_force(scen.robot, q, qd, qdd, r_p))(ph.q, ph.qd, ph.qdd)
    te = S[0, 3 * n_dof(scen)]
    z = simulate(model, s, te / scen.N, substeps=substeps)
    return SloshTrajectory(z, s)


def residual_amplitude_rim(model: SloshModel, z_end):
    """Highest rim level of the free oscillation left after the stop (m)."""
    w = model.omega
    amp = jnp.sqrt(jnp.sum(jnp.square(z_end[:2])) + jnp.sum(jnp.square(z_end[2:])) / (w * w) + 1e-12)
    return model.fill + model.rim_gain * amp


class SloshConstraints(NamedTuple):
    """Constraint blocks (<= 0 holds; ``terminal`` == 0)."""

    robot: Any
    cups: Any
    rim: Any
    jerk: Any
    terminal: Any


def constraints(scen, model: SloshModel, cup_index: int, margin, S, V, substeps: int = 4) -> SloshConstraints:
    """All constraints of the slosh-aware problem (module doc); ``scen`` is the filled scenario."""
    n = scen.robot.n_joints
    tr = slosh_along(scen, model, cup_index, S, substeps)
    robot_rows = jax.vmap(lambda x: node_constraints(scen, x)[: 8 * n])(S)

    def cup_rows(x, z, s):
        ph = joint_physical(scen, x)
        _, wrench = torques_and_wrenches(scen, ph.q, ph.qd, ph.qdd)
        wrench = wrench.at[cup_index].add(slosh_wrench(model, z, s))
        m = contact_margins(wrench, scen.cups, slip_twist_coupling=scen.slip_twist_coupling)
        return jnp.concatenate([m.lift, m.slip, m.tip, m.twist])

    cups = jax.vmap(cup_rows)(S, tr.z, tr.s)
    span = model.h_cup - model.fill
    rim = (rim_height(model, tr.z) + margin - model.h_cup) / span
    rim_end = (residual_amplitude_rim(model, tr.z[-1]) + margin - model.h_cup) / span
    jerk = jax.vmap(lambda x, u: interval_constraints(scen, x, u))(S[:-1], V)
    return SloshConstraints(robot_rows, cups, jnp.concatenate([rim, rim_end[None]]), jerk, terminal_residual(scen, S[-1]))


class SloshAwareResult(NamedTuple):
    """Result of ``solve_slosh_aware``: node states ``s``, controls ``v``, ``t_e`` (s), slosh
    states ``z`` [N+1, 4], the highest rim level ``rim_max`` (m, incl. after the stop), the
    largest violation ``max_violation`` (normalised), SLSQP ``success``/``message``/``nit``,
    and ``solve_time`` (s)."""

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


def solve_slosh_aware(scen, fill: float, init, *, cup_index: int | None = None, cup: ConicalCup = PAPER_CUP,
                      margin: float = 0.005, substeps: int = 4, maxiter: int = 200, tol: float = 1e-9) -> SloshAwareResult:
    """Slosh-aware time-optimal motion for cup ``cup_index`` (default: the last cup, the
    paper's cup 2) filled to ``fill`` (m), from ``init`` (a rigid ``Solution`` at the same N)."""
    from scipy.optimize import minimize

    if scen.path_following:
        raise ValueError("path_following = True is invalid for the slosh-aware problem: point to point only")
    ci = scen.n_cups - 1 if cup_index is None else int(cup_index)
    model = cup_model(cup, fill)
    fs = filled_scenario(scen, ci, model)
    n, N = fs.robot.n_joints, fs.N
    if np.shape(init.v) != (N, n):
        raise ValueError(f"init has controls of shape {np.shape(init.v)}; this scenario (N = {N}) needs {(N, n)}")
    y0 = start_state(fs)
    te0 = float(init.t_e)
    vs = te0**3 * control_scale(fs)

    def unpack(w):
        v = w[:-1].reshape(N, n) * vs[None, :]
        te = w[-1] * te0
        return rollout(y0, te, v, N), v

    def f(w):
        s, v = unpack(w)
        return objective(fs, s, v)

    def node_rows(x, z):
        ph = joint_physical(fs, x)
        _, wrench = torques_and_wrenches(fs, ph.q, ph.qd, ph.qdd)
        xy = fs.cups.position[ci]
        r_p = jnp.concatenate([xy, jnp.reshape(jnp.asarray(model.h_slosh, xy.dtype), (1,))])
        s_p = specific_force(fs.robot, ph.q, ph.qd, ph.qdd, r_p)
        wrench = wrench.at[ci].add(slosh_wrench(model, z, s_p))
        m = contact_margins(wrench, fs.cups, slip_twist_coupling=fs.slip_twist_coupling)
        return jnp.concatenate([node_constraints(fs, x)[: 8 * n], m.lift, m.slip, m.tip, m.twist])

    span = model.h_cup - model.fill

    def rim_rows(z):
        rim = (rim_height(model, z) + margin - model.h_cup) / span
        end = (residual_amplitude_rim(model, z[-1]) + margin - model.h_cup) / span
        return jnp.concatenate([rim, end[None]])

    def zeta(w):
        s, _ = unpack(w)
        return slosh_along(fs, model, ci, s, substeps).z

    def jerk_rows(w):
        s, v = unpack(w)
        return jax.vmap(lambda x, u: interval_constraints(fs, x, u))(s[:-1], v).ravel()

    def eq(w):
        s, _ = unpack(w)
        return terminal_residual(fs, s[-1])

    @xla_jit
    def ineq_and_jac(w):
        # stage-wise Jacobians chained with the (linear) roll-out and the slosh sensitivities:
        # no reverse pass through the whole trajectory
        s, _ = unpack(w)
        ds_dw = jax.jacfwd(lambda u: unpack(u)[0])(w)  # [N+1, ns, nw] (constant: linear roll-out)
        z, dz_dw = zeta(w), jax.jacfwd(zeta)(w)  # [N+1, 4], [N+1, 4, nw]
        c_n = jax.vmap(node_rows)(s, z)
        j_s, j_z = jax.vmap(jax.jacfwd(node_rows, argnums=(0, 1)))(s, z)
        j_n = jnp.einsum("kms,ksw->kmw", j_s, ds_dw) + jnp.einsum("kmz,kzw->kmw", j_z, dz_dw)
        c_r = rim_rows(z)
        j_r = jnp.einsum("rkz,kzw->rw", jax.jacfwd(rim_rows)(z), dz_dw)
        c_j, j_j = jerk_rows(w), jax.jacfwd(jerk_rows)(w)
        c = jnp.concatenate([c_n.ravel(), c_r, c_j])
        jac = jnp.concatenate([j_n.reshape(-1, w.shape[0]), j_r, j_j])
        return -c, -jac

    cache = {}

    def ineq_cached(w, which):
        key = w.tobytes()
        if key not in cache:
            cache.clear()
            c, j = ineq_and_jac(jnp.asarray(w))
            cache[key] = (np.asarray(c), np.asarray(j))
        return cache[key][which]

    fj = xla_jit(jax.value_and_grad(f))
    ej, ejac = xla_jit(eq), xla_jit(jax.jacfwd(eq))
    w0 = np.concatenate([np.asarray(init.v).ravel() / np.tile(np.asarray(vs), N), [1.0]])
    t0 = time.perf_counter()
    res = minimize(
        lambda w: tuple(np.asarray(a, float) for a in fj(jnp.asarray(w))), w0, jac=True, method="SLSQP",
        constraints=[
            {"type": "ineq", "fun": lambda w: ineq_cached(w, 0), "jac": lambda w: ineq_cached(w, 1)},
            {"type": "eq", "fun": lambda w: np.asarray(ej(jnp.asarray(w))), "jac": lambda w: np.asarray(ejac(jnp.asarray(w)))},
        ],
        bounds=[(None, None)] * (N * n) + [(0.05, 20.0)],
        options={"maxiter": maxiter, "ftol": tol},
    )
    wall = time.perf_counter() - t0
    w = jnp.asarray(res.x)
    s, v = unpack(w)
    viol = max(float(np.max(-ineq_cached(np.asarray(res.x), 0))), 0.0)
    viol = max(viol, float(jnp.max(jnp.abs(ej(w)))))
    tr = slosh_along(fs, model, ci, s, substeps)
    rim = max(float(jnp.max(rim_height(model, tr.z))), float(residual_amplitude_rim(model, tr.z[-1])))
    return SloshAwareResult(s, v, float(s[0, 3 * n]), tr.z, rim, viol, bool(res.success), str(res.message), int(res.nit), wall)


def as_solution(scen, fill: float, res: SloshAwareResult, cup_index: int | None = None, cup: ConicalCup = PAPER_CUP):
    """A ``jaxwaiter.Solution`` of the filled scenario for the slosh-aware trajectory (margins
    of the rigid rows; for ``write_solution`` and ``jaxwaiter slosh``). Status 0 when SLSQP
    converged with violation <= 1e-6, else 1."""
    from ..problem import constraint_names
    from ..solver.al import Multipliers, SolverState
    from ..solver.al import constraints as rigid_constraints
    from ..solver.solution import Solution
    from ..solver.solve import postprocess

    ci = scen.n_cups - 1 if cup_index is None else int(cup_index)
    fs = filled_scenario(scen, ci, cup_model(cup, fill))
    c = rigid_constraints(fs, res.s, res.v)
    lam = Multipliers(jnp.zeros_like(c.node), jnp.zeros_like(c.interval), jnp.zeros_like(c.terminal))
    ok = res.success and res.max_violation <= 1e-6
    st = SolverState(s=res.s, v=res.v, lam=lam, rho=jnp.asarray(1.0), reg=jnp.asarray(0.0), outer=jnp.asarray(res.nit),
                     inner_total=jnp.asarray(0), violation=jnp.asarray(res.max_violation), kkt=jnp.asarray(math.nan),
                     status=jnp.asarray(0 if ok else 1), done=jnp.asarray(True), stall=jnp.asarray(0), still=jnp.asarray(0))
    post = xla_jit(postprocess, static_argnums=(2,))(fs, st, 10)
    return fs, Solution(
        status=jnp.asarray(0 if ok else 1), multipliers=lam, kkt=jnp.asarray(math.nan), outer_iterations=jnp.asarray(res.nit),
        inner_iterations=jnp.asarray(0), rho=jnp.asarray(1.0), s=res.s, v=res.v, compile_time=0.0, solve_time=res.solve_time,
        constraint_names=tuple(constraint_names(fs)), joint_names=fs.robot.joint_names, cup_names=fs.cup_names,
        reason=f"slosh-aware (SLSQP single shooting), fill {fill * 1e3:.1f} mm: {res.message}", **post,
    )
