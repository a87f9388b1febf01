"""The paper's figures (Figs. 3-7) for a ``Solution``, each limit drawn as a labelled line.

``figures`` returns the matplotlib figures by file name; ``paper_figures`` writes them as PNG
(headless, Agg backend). Only the solution's arrays are read (time, q, qd, qdd, u, tau, wrench)
and the scenario's robot limits, cups and ``slip_twist_coupling``.

Limit lines carry a ``gid`` naming the limit and the joint or cup it belongs to, e.g.
``"tau_max:+:joint_1"``, ``"mu0 f_z:cup1"``, so that they can be found in a figure.
"""

from __future__ import annotations

import os

import jax
import jax.numpy as jnp
import numpy as np

from .dynamics.contact import TWIST_FACTOR
from .dynamics.kinematics import tray_pose

_LIMIT_STYLE = {"color": "0.1", "ls": "--", "lw": 0.9}
"""Style of a limit line that is no cup's (black dashed: no joint colour is black)."""
_LEGEND = {"fontsize": 7, "frameon": False}
"""Style of every legend."""


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _legend_right(ax) -> None:
    """The axes' legend outside the data area, to the right of the axes."""
    ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0, **_LEGEND)


def _joint_grid(plt, t, values, limits, names, *, what, symbol, unit, title, steps=False):
    """One panel per joint: ``values`` [T, n] (or [T-1, n] constant per interval when ``steps``)
    against +-``limits`` [n] (``symbol`` names the limit, e.g. 'qdd_max'); one legend below."""
    n = len(names)
    cols = (n + 1) // 2
    fig, axs = plt.subplots(2, cols, figsize=(3.6 * cols, 5.6), sharex=True, layout="constrained")
    axs = np.atleast_1d(axs).ravel()
    tt = np.repeat(t, 2)[1:-1] if steps else t
    handles = None
    for j, (nm, a) in enumerate(zip(names, axs)):
        y = np.repeat(values[:, j], 2) if steps else values[:, j]
        (line,) = a.plot(tt, y, color="tab:blue", lw=1.2, label=what)
        lim = float(limits[j])
        if np.isfinite(lim):
            hi = a.axhline(lim, gid=f"{symbol}:+:{nm}", label=f"+{symbol}", **_LIMIT_STYLE)
            a.axhline(-lim, gid=f"{symbol}:-:{nm}", label=f"-{symbol}", **_LIMIT_STYLE)
            a.set_title(f"{nm}:  |{symbol.split('_')[0]}| \u2264 {lim:.4g} {unit}", fontsize=9)
            handles = handles or [line, hi]
        else:
            a.set_title(f"{nm}   (no {symbol})", fontsize=9)
        a.grid(alpha=0.3)
    for a in axs[n:]:
        a.set_visible(False)
    for a in axs[max(0, n - cols):n]:
        a.set_xlabel("time t (s)")
    fig.suptitle(title)
    fig.supylabel(f"{what} ({unit})", fontsize=10)
    handles = handles or [line]
    labels = [what] + ([f"limit +-{symbol}"] if len(handles) > 1 else [])
    fig.legend(handles, labels, loc="outside lower center", ncol=2, **_LEGEND)
    return fig


def figures(scenario, solution) -> dict[str, object]:
    """The figures of a solution as matplotlib ``Figure`` objects, keyed by PNG file name:
    fig3_joints (positions, speeds / qd_max with the +-1 limits), fig3b_accelerations (qdd_max),
    fig4_jerk (qddd_max), fig5_torques (tau_max), and with cups fig6_forces (friction against
    mu0 f_z; the coupled slip quantity when slip_twist_coupling > 0; normal force against the
    lift limit f_z = 0) and fig7_tip_twist (|M_t| against r0 f_z, |M_z| against (2/3) mu0 r0 f_z),
    and with obstacles fig8_clearance (each body's distance to the nearest obstacle, the margin).
    The caller closes them (``matplotlib.pyplot.close``)."""
    plt = _plt()
    r = scenario.robot
    t = np.asarray(solution.time, dtype=float)
    q, qd, qdd, u, tau = (np.asarray(x, dtype=float) for x in (solution.q, solution.qd, solution.qdd, solution.u, solution.tau))
    names = list(r.joint_names)
    lim = r.limits()
    figs: dict[str, object] = {}

    fig, ax = plt.subplots(1, 2, figsize=(12, 4.2), layout="constrained")
    for j, nm in enumerate(names):
        (line,) = ax[0].plot(t, q[:, j], label=nm)
        qd_max = float(lim["qd_max"][j])
        speed = qd[:, j] / qd_max if np.isfinite(qd_max) else np.full_like(t, np.nan)  # no limit: nothing to normalise by
        ax[1].plot(t, speed, color=line.get_color(), label=nm if np.isfinite(qd_max) else f"{nm} (no qd_max)")
    ax[1].axhline(1.0, gid="qd_max:+", label="+qd_max (limit)", **_LIMIT_STYLE)
    ax[1].axhline(-1.0, gid="qd_max:-", label="-qd_max (limit)", **_LIMIT_STYLE)
    ax[0].set(xlabel="time t (s)", ylabel="joint position q (rad)", title="Joint coordinates")
    ax[1].set(xlabel="time t (s)", ylabel="joint speed qd / qd_max (-)", title="Normalised joint speeds", ylim=(-1.15, 1.15))
    for a in ax:
        a.grid(alpha=0.3)
    _legend_right(ax[1])
    figs["fig3_joints.png"] = fig

    figs["fig3b_accelerations.png"] = _joint_grid(
        plt, t, qdd, lim["qdd_max"], names, what="joint acceleration qdd", symbol="qdd_max", unit="rad/s^2",
        title="Joint accelerations and their limits",
    )
    figs["fig4_jerk.png"] = _joint_grid(
        plt, t, u, lim["qddd_max"], names, what="joint jerk u = qddd", symbol="qddd_max", unit="rad/s^3",
        title="Joint jerk (constant per interval) and its limits", steps=True,
    )
    figs["fig5_torques.png"] = _joint_grid(
        plt, t, tau, lim["tau_max"], names, what="motor torque Q_M", symbol="tau_max", unit="N m",
        title="Motor torques (friction, armature and cups included) and their limits",
    )
    if scenario.n_cups:
        figs.update(_cup_figures(plt, scenario, t, np.asarray(solution.wrench, dtype=float)))
    if scenario.obstacles is not None:
        figs["fig8_clearance.png"] = _clearance_figure(plt, scenario, t, q)
    return figs


def _clearance_figure(plt, scenario, t, q):
    """fig8_clearance: each body's distance to its nearest obstacle at the nodes, and the margin."""
    import jax
    import jax.numpy as jnp

    from .dynamics.clearance import body_names, body_obstacle_distances

    d = np.asarray(jax.vmap(lambda x: body_obstacle_distances(scenario, x))(jnp.asarray(q)))  # [T, B, O]
    fig, ax = plt.subplots(1, 1, figsize=(9.5, 4.2), layout="constrained")
    for b, name in enumerate(body_names(scenario)):
        ax.plot(t, np.min(d[:, b, :], axis=1), label=name, gid=f"clearance:{name}")
    ax.axhline(float(scenario.obstacles.margin), gid="clearance:margin", label="margin (limit)", **_LIMIT_STYLE)
    ax.set(xlabel="time t (s)", ylabel="distance to the nearest obstacle (m)", title="Clearance of the links, tray and cups")
    ax.grid(alpha=0.3)
    _legend_right(ax)
    return fig


def _cup_figures(plt, scenario, t, w) -> dict[str, object]:
    """fig6_forces and fig7_tip_twist from the wrenches w [T, k, 6] (tray frame E, at P)."""
    mu = np.asarray(scenario.cups.mu0, dtype=float)
    r0 = np.asarray(scenario.cups.footprint_radius, dtype=float)
    c = float(np.asarray(scenario.slip_twist_coupling))
    f_t = np.hypot(w[..., 0], w[..., 1])
    f_z, m_t, m_z = w[..., 2], np.hypot(w[..., 3], w[..., 4]), np.abs(w[..., 5])
    out = {}

    fig, ax = plt.subplots(2, 1, figsize=(9.5, 6.5), sharex=True, layout="constrained")
    if c > 0:
        slip_label, slip_title = f"|f_t| + {c:g} |M_z| / ((2/3) r0)", f"Coupled slip condition (c = {c:g}) and its limit"
    else:
        slip_label, slip_title = "|f_t|", "Friction force and its limit"
    for i, cn in enumerate(scenario.cup_names):
        slip = f_t[:, i] + c * m_z[:, i] / (TWIST_FACTOR * r0[i])
        (line,) = ax[0].plot(t, slip, label=f"{cn}: {slip_label}")
        ax[0].plot(t, mu[i] * f_z[:, i], color=line.get_color(), gid=f"mu0 f_z:{cn}", label=f"{cn}: limit mu0 f_z (mu0 = {mu[i]:g})", **_cup_limit())
        ax[1].plot(t, f_z[:, i], color=line.get_color(), label=f"{cn}: f_z")
    ax[1].axhline(0.0, gid="f_z >= 0", label="limit f_z >= 0 (lift-off)", **_LIMIT_STYLE)
    ax[0].set(ylabel="friction force (N)", title=slip_title)
    ax[1].set(xlabel="time t (s)", ylabel="normal force f_z (N)", title="Normal force and the lift-off limit")
    for a in ax:
        a.grid(alpha=0.3)
        _legend_right(a)
    out["fig6_forces.png"] = fig

    fig, ax = plt.subplots(2, 1, figsize=(9.5, 6.5), sharex=True, layout="constrained")
    for i, cn in enumerate(scenario.cup_names):
        (line,) = ax[0].plot(t, m_t[:, i], label=f"{cn}: |M_t|")
        ax[0].plot(t, r0[i] * f_z[:, i], color=line.get_color(), gid=f"r0 f_z:{cn}", label=f"{cn}: limit r0 f_z", **_cup_limit())
        ax[1].plot(t, m_z[:, i], color=line.get_color(), label=f"{cn}: |M_z|")
        ax[1].plot(t, TWIST_FACTOR * mu[i] * r0[i] * f_z[:, i], color=line.get_color(), gid=f"(2/3) mu0 r0 f_z:{cn}",
                   label=f"{cn}: limit (2/3) mu0 r0 f_z", **_cup_limit())
    ax[0].set(ylabel="tipping moment |(M_x, M_y)| (N m)", title="Tipping moment and its limit")
    ax[1].set(xlabel="time t (s)", ylabel="twisting moment |M_z| (N m)", title="Twisting moment and its limit")
    for a in ax:
        a.grid(alpha=0.3)
        _legend_right(a)
    out["fig7_tip_twist.png"] = fig
    return out


def _cup_limit() -> dict:
    """Style of a cup's limit line (in the cup's colour)."""
    return {"ls": "--", "lw": 0.9}


def _save_over_time(plt, fig, ax, out_dir: str, name: str) -> str:
    """Grid, legend on the right, write ``out_dir``/``name``; returns the path."""
    ax.grid(alpha=0.3)
    _legend_right(ax)
    os.makedirs(out_dir, exist_ok=True)
    path = os.path.join(out_dir, name)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def deflection_figure(solution, out_dir: str) -> str:
    """Write fig9_deflection.png: each joint's deflection q_motor - q_link (flexible joints,
    ``solution.extra_states``) less its static value at the start, over time; returns the path."""
    plt = _plt()
    t = np.asarray(solution.time, dtype=float)
    n = np.asarray(solution.q).shape[1]
    delta = np.asarray(solution.extra_states, dtype=float)[:, :n]
    fig, ax = plt.subplots(figsize=(8, 4.2), layout="constrained")
    for j, nm in enumerate(solution.joint_names):
        ax.plot(t, 1e3 * (delta[:, j] - delta[0, j]), marker=".", label=nm)
    ax.set(xlabel="time t (s)", ylabel="deflection change (mrad)", title="Joint deflection q_motor - q_link (less the start's static sag)")
    return _save_over_time(plt, fig, ax, out_dir, "fig9_deflection.png")


def tray_vibration_figure(scenario, solution, out_dir: str) -> str:
    """Write fig10_tray_vibration.png: the tray's vibration on flexible joints, its position on
    the link side less the motor side's (q_link = q_motor - delta, ``solution.extra_states``;
    world frame, x / y / z and the distance), less the start's static sag, over time; returns
    the path. ``scenario``: the motor scenario of the solution (its robot carries the tray)."""
    plt = _plt()
    t = np.asarray(solution.time, dtype=float)
    q_m = np.asarray(solution.q, dtype=float)
    q_l = q_m - np.asarray(solution.extra_states, dtype=float)[:, : q_m.shape[1]]
    pos = jax.jit(jax.vmap(lambda q: tray_pose(scenario.robot, q).pos))
    d = 1e3 * (np.asarray(pos(jnp.asarray(q_l))) - np.asarray(pos(jnp.asarray(q_m))))
    d = d - d[0]
    fig, ax = plt.subplots(figsize=(8, 4.2), layout="constrained")
    for i, axis in enumerate("xyz"):
        ax.plot(t, d[:, i], marker=".", label=axis)
    ax.plot(t, np.linalg.norm(d, axis=1), color="k", lw=1.2, label="distance")
    ax.set(xlabel="time t (s)", ylabel="tray displacement (mm)",
           title="Tray vibration: link-side less motor-side tray position (world frame, less the start's sag)")
    return _save_over_time(plt, fig, ax, out_dir, "fig10_tray_vibration.png")


def paper_figures(scenario, solution, out_dir: str) -> list[str]:
    """Write the PNG files of ``figures`` (fig3_joints.png ... fig7_tip_twist.png) into
    ``out_dir``; returns the paths."""
    plt = _plt()
    os.makedirs(out_dir, exist_ok=True)
    paths = []
    for name, fig in figures(scenario, solution).items():
        p = os.path.join(out_dir, name)
        fig.savefig(p, dpi=110)
        plt.close(fig)
        paths.append(p)
    return paths
