"""Post-processing of a solver state: the physical trajectory (joint positions to accelerations,
jerks), torques and cup wrenches, every constraint's margin at the nodes, the largest violation
at the nodes and on a finer grid between them, the friction each cup needs, and the KKT residual.
Pure JAX, one program per problem structure.

Shapes: N+1 nodes, n joints, k cups; the fine grid has ``fine_factor`` - 1 points per interval.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from ..dynamics.contact import required_friction
from ..problem import (
    interpolate,
    interval_constraints,
    joint_physical,
    n_dof,
    node_constraints_from,
    objective,
    terminal_residual,
    torques_and_wrenches,
)
from ..scenario.scenario import Scenario
from .kkt import kkt_residual, violation
from .types import Constraints, SolverState


def postprocess(scen: Scenario, st: SolverState, fine_factor: int) -> dict:
    """Physical trajectory, torques, wrenches, margins, fine-grid violation and KKT residual of a
    solver state (pure JAX; shared by ``solve``, ``functional.solve_jax``, the staged solve and the sweeps)."""
    n, N = n_dof(scen), scen.N
    s, v = st.s, st.v
    te = s[0, 3 * n]
    thetas = (jnp.arange(1, fine_factor) / fine_factor).astype(s.dtype)
    fine_s = jax.vmap(lambda x, u: jax.vmap(lambda th: interpolate(x, u, th, N))(thetas))(s[:-1], v)

    def at_state(x):
        # one Newton-Euler pass per state gives the torques, wrenches and node constraints
        ph_x = joint_physical(scen, x)
        tau_x, wrench_x = torques_and_wrenches(scen, ph_x.q, ph_x.qd, ph_x.qdd)
        return ph_x, tau_x, wrench_x, node_constraints_from(scen, ph_x, tau_x, wrench_x)

    # the nodes and the fine grid between them in one batch
    ph_all, tau_all, wrench_all, c_all = jax.vmap(at_state)(jnp.concatenate([s, fine_s.reshape(-1, s.shape[1])]))
    ph = jax.tree_util.tree_map(lambda a: a[: N + 1], ph_all)
    tau, wrench = tau_all[: N + 1], wrench_all[: N + 1]
    ci = jax.vmap(lambda x, u: interval_constraints(scen, x, u))(s[:-1], v)
    c = Constraints(c_all[: N + 1], ci, terminal_residual(scen, s[-1]))
    fine_c = c_all[N + 1 :]
    viol = violation(c)
    fine_viol = jnp.maximum(viol, jnp.max(jnp.maximum(fine_c, 0.0)))
    # smallest mu at which each cup's slip and twist conditions hold at every node and fine-grid state
    min_friction = jnp.max(required_friction(wrench_all, scen.cups, scen.slip_twist_coupling), axis=0)
    stat, comp = kkt_residual(scen, s, v, st.lam, c)
    return dict(
        t_e=te,
        time=jnp.linspace(0.0, 1.0, N + 1) * te,
        q=ph.q,
        qd=ph.qd,
        qdd=ph.qdd,
        u=(v if not scen.path_following else v[:, :1] * (scen.qe - scen.q0)[None, :]) / te**3,
        tau=tau,
        wrench=wrench,
        node_margins=c.node,
        jerk_margins=c.interval,
        terminal_residual=c.terminal,
        objective=objective(scen, s, v),
        max_violation=viol,
        max_violation_fine=fine_viol,
        min_friction=min_friction,
        stationarity=stat,
        complementarity=comp,
    )


__all__ = ["postprocess"]
