"""The paper's figures (Figs. 3-7) for a ``Solution``: PNG files, headless (Agg backend)."""

from __future__ import annotations

import os

import numpy as np

from .dynamics.contact import TWIST_FACTOR


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def paper_figures(scenario, solution, out_dir: str) -> list[str]:
    """Write fig3_joints.png ... fig7_tip_twist.png into ``out_dir``; returns the paths."""
    plt = _plt()
    os.makedirs(out_dir, exist_ok=True)
    r = scenario.robot
    t = np.asarray(solution.time)
    q, qd, u, tau = (np.asarray(x) for x in (solution.q, solution.qd, solution.u, solution.tau))
    w = np.asarray(solution.wrench)
    names = scenario.robot.joint_names
    paths = []

    def save(fig, name):
        p = os.path.join(out_dir, name)
        fig.tight_layout()
        fig.savefig(p, dpi=110)
        plt.close(fig)
        paths.append(p)

    fig, ax = plt.subplots(1, 2, figsize=(11, 4))
    for j, nm in enumerate(names):
        ax[0].plot(t, q[:, j], label=nm)
        lim = float(r.qd_max[j])
        ax[1].plot(t, qd[:, j] / lim if np.isfinite(lim) else qd[:, j], label=nm)
    ax[0].set(xlabel="t (s)", ylabel="q (rad)", title="Joint coordinates")
    ax[1].set(xlabel="t (s)", ylabel="qd / qd_max", title="Normalised joint speeds", ylim=(-1.05, 1.05))
    ax[0].legend(fontsize=7)
    save(fig, "fig3_joints.png")

    fig, ax = plt.subplots(figsize=(6, 4))
    tc = np.repeat(t, 2)[1:-1]
    for j, nm in enumerate(names):
        ax.plot(tc, np.repeat(u[:, j], 2), label=nm)
    ax.set(xlabel="t (s)", ylabel="u = qddd (rad/s^3)", title="Jerk")
    ax.legend(fontsize=7)
    save(fig, "fig4_jerk.png")

    fig, axs = plt.subplots(2, (len(names) + 1) // 2, figsize=(12, 5), sharex=True)
    for j, (nm, a) in enumerate(zip(names, axs.ravel())):
        a.plot(t, tau[:, j])
        lim = float(r.tau_max[j])
        if np.isfinite(lim):
            a.axhline(lim, color="r", ls="--", lw=0.8)
            a.axhline(-lim, color="r", ls="--", lw=0.8)
        a.set(title=nm, xlabel="t (s)", ylabel="Q_M (N m)")
    save(fig, "fig5_torques.png")

    if scenario.n_cups:
        mu = np.asarray(scenario.cups.mu0)
        r0 = np.asarray(scenario.cups.footprint_radius)
        fig, ax = plt.subplots(1, 2, figsize=(11, 4))
        for i, cn in enumerate(scenario.cup_names):
            ft = np.hypot(w[:, i, 0], w[:, i, 1])
            (line,) = ax[0].plot(t, ft, label=f"{cn} |f_t|")
            ax[0].plot(t, mu[i] * w[:, i, 2], "--", color=line.get_color(), lw=0.8, label=f"{cn} mu0 f_z")
            ax[1].plot(t, w[:, i, 2], label=cn)
        ax[0].set(xlabel="t (s)", ylabel="N", title="Friction force and its limit")
        ax[1].set(xlabel="t (s)", ylabel="f_z (N)", title="Normal force")
        ax[0].legend(fontsize=7)
        ax[1].legend(fontsize=7)
        save(fig, "fig6_forces.png")

        fig, ax = plt.subplots(1, 2, figsize=(11, 4))
        for i, cn in enumerate(scenario.cup_names):
            mt = np.hypot(w[:, i, 3], w[:, i, 4])
            (line,) = ax[0].plot(t, mt - r0[i] * w[:, i, 2], label=cn)
            ax[1].plot(t, np.abs(w[:, i, 5]) - TWIST_FACTOR * mu[i] * r0[i] * w[:, i, 2], color=line.get_color(), label=cn)
        ax[0].axhline(0.0, color="r", ls="--", lw=0.8)
        ax[1].axhline(0.0, color="r", ls="--", lw=0.8)
        ax[0].set(xlabel="t (s)", ylabel="|M_t| - r0 f_z (N m)", title="Tipping torque minus its limit (<= 0 holds)")
        ax[1].set(xlabel="t (s)", ylabel="|M_z| - 2/3 mu0 r0 f_z (N m)", title="Twisting torque minus its limit")
        ax[0].legend(fontsize=7)
        save(fig, "fig7_tip_twist.png")
    return paths
