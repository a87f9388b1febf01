"""Sloshing checks of a solved trajectory: the mechanical model over filling heights, the SPH
study, the written results (``slosh.json``, ``cup_motion.npz``, a figure), and the slosh-aware
re-solve of a rigid optimum. The ``jaxwaiter slosh`` and ``jaxwaiter solve --fill`` commands
call these."""

from __future__ import annotations

import json
import os

import numpy as np

H_CUP = 0.088
"""Height (m) of the paper's cup: a surface at or above it spills."""


def model_rim_levels(scen, sol, fills, cup_index, dt=0.002, t_after=0.3, vibration=None):
    """Rim level (m) over time along the solution for each filling, from the mechanical model
    driven densely (dt) by the exact trajectory (plus, with ``vibration`` = (Hz, m/s^2), the
    acceleration amp sin(2 pi f t) on every world axis while t <= t_e, as in the SPH).
    Returns (t [T], rim [F, T])."""
    import jax
    import jax.numpy as jnp

    from ..dynamics.kinematics import tray_pose
    from .geometry import PAPER_CUP
    from .slosh_model import cup_model, rim_height, simulate
    from .trajectory import dense_joints, specific_force

    js = dense_joints(sol, dt, t_after)
    xy = np.asarray(scen.cups.position)[cup_index]

    t = jnp.asarray(js.t)
    if vibration is None:
        a_vib = jnp.zeros((t.shape[0], 3))
    else:
        on = (t <= float(sol.t_e)).astype(t.dtype)
        a_vib = (vibration[1] * jnp.sin(2 * np.pi * vibration[0] * t) * on)[:, None] * jnp.ones((1, 3))

    @jax.jit
    def series(model, q, qd, qdd, r_p, a_v):
        def one(a, b, c, av):
            rot = tray_pose(scen.robot, a).rot
            return specific_force(scen.robot, a, b, c, r_p) + rot.T @ av

        s = jax.vmap(one)(q, qd, qdd, a_v)
        return rim_height(model, simulate(model, s, dt))

    rims = []
    for h in fills:
        m = cup_model(PAPER_CUP, float(h))
        r_p = jnp.asarray([xy[0], xy[1], float(m.h_slosh)])
        rims.append(np.asarray(series(m, jnp.asarray(js.q), jnp.asarray(js.qd), jnp.asarray(js.qdd), r_p, a_vib)))
    return js.t, np.stack(rims)


def _rim_rows(fills, t, rims):
    return [{"fill": float(h), "rim_max": float(r.max()), "t_rim_max": float(t[r.argmax()]), "spills": bool(r.max() >= H_CUP)}
            for h, r in zip(fills, rims)]


def slosh_check(scen, sol, fills, cup_index: int, out: str, *, solution_file: str = "", dx: float = 0.004,
                t_after: float = 0.3, vibration=None, model_only: bool = False, plots: bool = True) -> dict:
    """The sloshing check of ``jaxwaiter slosh``: the mechanical model's highest surface at the
    wall for every filling (with and without ``vibration``), the cup-frame motion written to
    ``out/cup_motion.npz``, unless ``model_only`` the SPH of every filling along it, the figure
    ``out/slosh_model_rim.png``; the result is written to ``out/slosh.json`` and returned."""
    from .study import h_crit, run_case, save_motion
    from .trajectory import cup_frame_motion, dense_joints

    os.makedirs(out, exist_ok=True)
    t_e = float(sol.t_e)
    t, rims = model_rim_levels(scen, sol, fills, cup_index, t_after=t_after)
    result = {"solution": solution_file, "t_e": t_e, "cup": scen.cup_names[cup_index], "h_cup": H_CUP,
              "model": _rim_rows(fills, t, rims)}
    if vibration:
        _, rims_v = model_rim_levels(scen, sol, fills, cup_index, t_after=t_after, vibration=vibration)
        result["model_vibration"] = _rim_rows(fills, t, rims_v)
    js = dense_joints(sol, 0.002, t_after)
    motion_file = os.path.join(out, "cup_motion.npz")
    save_motion(motion_file, cup_frame_motion(scen.robot, js, np.asarray(scen.cups.position)[cup_index]), t_e)
    result["motion_file"] = motion_file
    if not model_only:
        cases = {"rigid": run_case(motion_file, fills, dx, None, t_after)}
        if vibration:
            cases["vibration"] = run_case(motion_file, fills, dx, vibration, t_after)
        for c in cases.values():
            c["h_crit_bracket"] = list(h_crit(c))
        result["sph"] = cases
    with open(os.path.join(out, "slosh.json"), "w") as fh:
        json.dump(result, fh, indent=1)
    if plots:
        plot_rim_levels(t, fills, rims, t_e, os.path.join(out, "slosh_model_rim.png"))
    return result


def plot_rim_levels(t, fills, rims, t_e: float, path: str) -> str:
    """The model's free surface at the wall over time, one line per filling; returns ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    for h, r in zip(fills, rims):
        ax.plot(t, r * 1e3, label=f"{h * 1e3:.0f} mm")
    ax.axhline(H_CUP * 1e3, color="k", ls="--", lw=1)
    ax.axvline(t_e, color="gray", ls=":", lw=1)
    ax.set(xlabel="t (s)", ylabel="free surface at the wall (mm)", title="mechanical slosh model along the trajectory")
    ax.legend(fontsize=7, ncol=3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def solve_filled(scen, sol_rigid, fill: float, margin: float, cup_index=None, options=None, slosh=None):
    """The slosh-aware optimum for the cup ``cup_index`` (default: the last) filled to ``fill``
    (m) with the surface at least ``margin`` (m) below the rim for every model of ``slosh``
    (``SloshOptions``; None: the calibrated band), by the main solver with the slosh states as
    shooting states (``slosh_ocp``), warm-started from the rigid optimum ``sol_rigid``; returns
    (filled scenario, Solution, SloshAwareResult)."""
    from .slosh_ocp import as_solution, solve_slosh_aware

    res = solve_slosh_aware(scen, fill, sol_rigid, cup_index=cup_index, margin=margin, options=options, slosh=slosh)
    fs, sol = as_solution(scen, fill, res, cup_index, margin=margin, slosh=slosh)
    return fs, sol, res
