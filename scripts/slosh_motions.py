"""Cup-frame motions of the rigid optimum and of slosh-aware optima for the SPH
(``scripts/liquid_study.py`` reads them): the paper scenario (or another) at N intervals, the
last cup filled to each height, the slosh rows holding for every model of ``SloshOptions``
(by default the SPH-calibrated frequency band). Unless ``--no-chain``, the fillings are
solved in ascending order, each from the previous filling's slosh-aware optimum (the first
from the rigid optimum). Writes OUT/rigid.npz, OUT/aware<mm>.npz (the
motion of ``trajectory.cup_frame_motion`` plus t_e), OUT/motions.json and OUT/README.txt (t_e,
status, KKT, the model's highest surface at the wall for each file).

    python scripts/slosh_motions.py [--scenario paper] [--N 50] [--fill 0.040,0.050,0.055]
        [--margin 0.005] [--omega-scales 0.90,0.95,1.0] [--gain-scale G] [--max-iterations 600]
        [--no-chain] [--out DIR]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))


def write_motion(path: str, scen, sol, cup_index: int, t_after: float) -> None:
    """The cup-frame motion of ``sol`` for cup ``cup_index`` sampled every 2 ms, to ``path``."""
    from jaxwaiter.liquid.study import save_motion
    from jaxwaiter.liquid.trajectory import cup_frame_motion, dense_joints

    js = dense_joints(sol, 0.002, t_after)
    save_motion(path, cup_frame_motion(scen.robot, js, np.asarray(scen.cups.position)[cup_index]), float(sol.t_e))


def write_summary(a, scen, ci: int, slosh, rows) -> None:
    """OUT/motions.json and OUT/README.txt for the files written so far (``rows``)."""
    with open(os.path.join(a.out, "motions.json"), "w") as fh:
        json.dump({"scenario": a.scenario, "N": a.N, "margin_m": a.margin, "rim_m": 0.088, "files": rows}, fh, indent=1)
    lines = [f"Cup-frame motions ({a.scenario}, N = {a.N}, cup {scen.cup_names[ci]}; rim 88 mm, margin {a.margin * 1e3:.1f} mm).",
             "Slosh-aware: the rows hold for the models omega x " + ", ".join(f"{w:g}" for w in slosh.omega_scales)
             + " of the linear theory, rim gain x the value below; 'band rim' = highest surface of those models at the nodes,",
             "'theory rim' = the linear theory (omega x 1, gain x 1) along the dense motion, after the stop included.", ""]
    r0 = rows[0]
    lines.append(f"rigid.npz: t_e {r0['t_e']:.5f} s, {r0['status'].split(':')[0]}, KKT {r0['kkt']:.1e}; theory rim max "
                 + ", ".join(f"{float(k) * 1e3:.0f} mm fill: {v * 1e3:.1f} mm" for k, v in r0["model_rim_max_m"].items()))
    for r in rows[1:]:
        lines.append(f"{r['file']}: t_e {r['t_e']:.5f} s, {'CONVERGED' if r['converged'] else 'NOT CONVERGED'} "
                     f"({r['iterations']} iterations), KKT {r['kkt']:.1e}, violation {r['max_violation']:.1e}, gain x {r['gain_scale']:.3f}; "
                     f"band rim max {r['band_rim_max_m'] * 1e3:.1f} mm, theory rim max {r['theory_rim_max_dense_m'] * 1e3:.1f} mm")
    with open(os.path.join(a.out, "README.txt"), "w") as fh:
        fh.write("\n".join(lines) + "\n")


def main(argv=None) -> int:
    import jax

    jax.config.update("jax_enable_x64", True)
    import jaxwaiter as jw
    from jaxwaiter.liquid.slosh_options import SloshOptions
    from jaxwaiter.liquid.workflow import model_rim_levels, solve_filled

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", default="paper")
    ap.add_argument("--N", type=int, default=50)
    ap.add_argument("--fill", default="0.040,0.050,0.055")
    ap.add_argument("--margin", type=float, default=0.005)
    ap.add_argument("--omega-scales", default=None, help="frequency / theory of each model, e.g. 0.90,0.95,1.0")
    ap.add_argument("--gain-scale", type=float, default=None, help="rim gain / theory (default: the calibrated one)")
    ap.add_argument("--max-iterations", type=int, default=600, help="interior-point iteration cap of the slosh-aware solves")
    ap.add_argument("--t-after", type=float, default=0.3)
    ap.add_argument("--verbose", type=int, default=0)
    ap.add_argument("--no-chain", action="store_true", help="start every filling from the rigid optimum")
    ap.add_argument("--out", default="slosh_motions")
    a = ap.parse_args(argv)
    fills = sorted(float(x) for x in a.fill.split(","))
    kw = {} if a.omega_scales is None else {"omega_scales": tuple(float(x) for x in a.omega_scales.split(","))}
    slosh = SloshOptions(gain_scale=a.gain_scale, max_iterations=a.max_iterations, **kw)
    os.makedirs(a.out, exist_ok=True)
    scen = jw.load_scenario(a.scenario).replace(N=a.N)
    ci = scen.n_cups - 1
    opts = jw.SolverOptions(verbose=a.verbose)
    t0 = time.perf_counter()
    rigid = jw.solve(scen)
    _, rims = model_rim_levels(scen, rigid, fills, ci, t_after=a.t_after)
    write_motion(os.path.join(a.out, "rigid.npz"), scen, rigid, ci, a.t_after)
    rows = [{"file": "rigid.npz", "problem": "rigid optimum (cups as in the scenario)", "t_e": float(rigid.t_e),
             "status": rigid.message, "kkt": float(rigid.kkt), "iterations": int(rigid.inner_iterations),
             "model_rim_max_m": {f"{h:.3f}": float(r.max()) for h, r in zip(fills, rims)},
             "wall_s": time.perf_counter() - t0}]
    print(json.dumps(rows[-1]), flush=True)
    write_summary(a, scen, ci, slosh, rows)
    start, start_name = rigid, "rigid optimum"
    for h in fills:
        t0 = time.perf_counter()
        fs, sol, res = solve_filled(scen, start, h, a.margin, options=opts, slosh=slosh)
        name = f"aware{round(h * 1e3):d}.npz"
        write_motion(os.path.join(a.out, name), fs, sol, ci, a.t_after)
        _, r_theory = model_rim_levels(fs, sol, [h], ci, t_after=a.t_after)
        rows.append({"file": name, "problem": f"slosh-aware, fill {h * 1e3:.1f} mm, margin {a.margin * 1e3:.1f} mm",
                     "fill_m": h, "omega_scales": list(slosh.omega_scales), "gain_scale": slosh.gain_at(h),
                     "t_e": res.t_e, "converged": bool(int(sol.status) == 0), "status": sol.message, "kkt": res.kkt,
                     "max_violation": res.max_violation, "iterations": res.nit,
                     "band_rim_max_m": res.rim_max, "theory_rim_max_dense_m": float(r_theory.max()),
                     "solve_s": res.solve_time, "compile_s": float(res.solution.compile_time),
                     "started_from": start_name, "wall_s": time.perf_counter() - t0})
        print(json.dumps(rows[-1]), flush=True)
        write_summary(a, scen, ci, slosh, rows)
        if not a.no_chain:
            start, start_name = res.solution, f"slosh-aware optimum for {h * 1e3:.1f} mm"
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
