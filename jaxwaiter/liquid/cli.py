"""The ``jaxwaiter slosh`` subcommand and the ``solve --fill`` hook (self-contained; the main
parser in ``jaxwaiter.cli`` only registers them)."""

from __future__ import annotations

import json
import os
import sys

import numpy as np


def add_parser(sub) -> None:
    """Register ``jaxwaiter slosh``."""
    p = sub.add_parser("slosh", help="sloshing check of a solution: mechanical model and SPH over filling heights")
    p.add_argument("solution", help="solution.json written by `jaxwaiter solve` (or its directory)")
    p.add_argument("--fill", default="0.020:0.060:9", help="filling heights (m): a:b:n or a,b,c")
    p.add_argument("--vibration", default=None, help="F,A: also run with A m/s^2 at F Hz on all three axes (paper: 5,2)")
    p.add_argument("--cup", type=int, default=None, help="index of the filled cup (default: the last one, the paper's cup 2)")
    p.add_argument("--dx", type=float, default=0.004, help="SPH particle spacing (m)")
    p.add_argument("--t-after", type=float, default=0.3, help="simulated time after the stop (s)")
    p.add_argument("--model-only", action="store_true", help="mechanical model only (no SPH)")
    p.add_argument("--out", default=None, help="output directory (default: the solution's directory)")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    p.set_defaults(func=cmd_slosh)


def _fills(text: str):
    from .study import parse_fill

    try:
        fills = parse_fill(text)
    except ValueError:
        fills = []
    if not fills or any(not (0.0 < h < 0.088) for h in fills):
        raise SystemExit(f"jaxwaiter: error: --fill = {text!r} is invalid: heights in (0, 0.088) m as a:b:n or a,b,c")
    return fills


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


def cmd_slosh(args) -> int:
    from ..io import read_solution
    from .study import h_crit, run_case, save_motion
    from .trajectory import cup_frame_motion, dense_joints

    fills = _fills(args.fill)
    scen, sol = read_solution(args.solution)
    ci = scen.n_cups - 1 if args.cup is None else args.cup
    if not 0 <= ci < scen.n_cups:
        print(f"jaxwaiter: error: --cup = {args.cup} is invalid: 0 <= index < {scen.n_cups}", file=sys.stderr)
        return 2
    vib = None
    if args.vibration:
        try:
            vib = tuple(float(v) for v in args.vibration.split(","))
            assert len(vib) == 2 and vib[0] > 0 and vib[1] >= 0
        except (ValueError, AssertionError):
            print(f"jaxwaiter: error: --vibration = {args.vibration!r} is invalid: F,A with F > 0 Hz, A >= 0 m/s^2", file=sys.stderr)
            return 2
    out = args.out or (args.solution if os.path.isdir(args.solution) else os.path.dirname(args.solution) or ".")
    os.makedirs(out, exist_ok=True)
    t_e = float(sol.t_e)
    t, rims = model_rim_levels(scen, sol, fills, ci, t_after=args.t_after)
    h_cup = 0.088
    model = [{"fill": float(h), "rim_max": float(r.max()), "t_rim_max": float(t[r.argmax()]), "spills": bool(r.max() >= h_cup)}
             for h, r in zip(fills, rims)]
    result = {"solution": os.path.abspath(args.solution), "t_e": t_e, "cup": scen.cup_names[ci], "h_cup": h_cup, "model": model}
    if vib:
        _, rims_v = model_rim_levels(scen, sol, fills, ci, t_after=args.t_after, vibration=vib)
        result["model_vibration"] = [{"fill": float(h), "rim_max": float(r.max()), "t_rim_max": float(t[r.argmax()]),
                                      "spills": bool(r.max() >= h_cup)} for h, r in zip(fills, rims_v)]
    print(f"{scen.name}: t_e {t_e:.4f} s, cup {scen.cup_names[ci]} (paper cup: 46/72 mm, 88 mm high)")
    print(f"{'fill mm':>8} {'model rim max mm':>17} {'at t s':>7} {'spills':>7}")
    for m in model:
        print(f"{m['fill'] * 1e3:8.1f} {m['rim_max'] * 1e3:17.1f} {m['t_rim_max']:7.3f} {('yes' if m['spills'] else 'no'):>7}")
    for m in result.get("model_vibration", []):
        print(f"{m['fill'] * 1e3:8.1f} {m['rim_max'] * 1e3:17.1f} {m['t_rim_max']:7.3f} {('yes' if m['spills'] else 'no'):>7}  (with vibration)")
    js = dense_joints(sol, 0.002, args.t_after)
    motion_file = os.path.join(out, "cup_motion.npz")
    save_motion(motion_file, cup_frame_motion(scen.robot, js, np.asarray(scen.cups.position)[ci]), t_e)
    result["motion_file"] = motion_file
    if not args.model_only:
        cases = {"rigid": run_case(motion_file, fills, args.dx, None, args.t_after)}
        if vib:
            cases["vibration"] = run_case(motion_file, fills, args.dx, vib, args.t_after)
        for name, c in cases.items():
            c["h_crit_bracket"] = list(h_crit(c))
            print(f"SPH {name}: dx {args.dx * 1e3:.1f} mm, {c['steps']} steps in {c['wall_s_incl_compile']:.1f} s; "
                  f"h_crit in ({c['h_crit_bracket'][0]}, {c['h_crit_bracket'][1]}]")
            for f in c["fills"]:
                ts = f"{f['first_spill_time']:.3f} s" if f["first_spill_time"] is not None else "-"
                print(f"  fill {f['fill'] * 1e3:5.1f} mm: {f['n_spilled']:5d} of {f['n_fluid']} particles spilled, first at {ts}")
        result["sph"] = cases
    path = os.path.join(out, "slosh.json")
    with open(path, "w") as fh:
        json.dump(result, fh, indent=1)
    if not args.no_plots:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(7, 4))
        for h, r in zip(fills, rims):
            ax.plot(t, r * 1e3, label=f"{h * 1e3:.0f} mm")
        ax.axhline(h_cup * 1e3, color="k", ls="--", lw=1)
        ax.axvline(t_e, color="gray", ls=":", lw=1)
        ax.set(xlabel="t (s)", ylabel="free surface at the wall (mm)", title="mechanical slosh model along the trajectory")
        ax.legend(fontsize=7, ncol=3)
        fig.tight_layout()
        fig.savefig(os.path.join(out, "slosh_model_rim.png"), dpi=120)
        plt.close(fig)
    print(f"wrote {path}")
    return 0


def solve_filled(scen, sol_rigid, fill: float, margin: float, cup_index=None, maxiter: int = 200):
    """The ``solve --fill`` hook: slosh-aware optimum warm-started from the rigid one; returns
    (filled scenario, Solution, SloshAwareResult)."""
    from .slosh_ocp import as_solution, solve_slosh_aware

    res = solve_slosh_aware(scen, fill, sol_rigid, cup_index=cup_index, margin=margin, maxiter=maxiter)
    fs, sol = as_solution(scen, fill, res, cup_index)
    return fs, sol, res
