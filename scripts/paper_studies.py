"""The paper scenario's studies at full size: friction sweep, cup-position heat map, layout design.

    python scripts/paper_studies.py --out out/studies                 # N = 150 (a GPU, or patience)
    python scripts/paper_studies.py --out out/studies --N 30 --mu0 0.3:1.0:4 --grid 3x3 --design-steps 3

Writes into --out: the sweeps' rows (resumable directories), t_e_vs_mu0.png,
t_e_over_position_cup1.png, layout.json and studies.json (the mu0 at which the stand-in takes
the paper's 1.23 s, t_e before and after the design, timings, device).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True)
    ap.add_argument("--N", type=int, default=150)
    ap.add_argument("--mu0", default="0.3:1.0:15")
    ap.add_argument("--grid", default="7x5", help="x by y points of cup 1's position sweep")
    ap.add_argument("--chunk", type=int, default=64)
    ap.add_argument("--design-steps", type=int, default=30)
    ap.add_argument("--skip", default="", help="comma list of parts to skip: mu0,grid,design")
    args = ap.parse_args(argv)

    import jax

    import jaxwaiter as jw
    from jaxwaiter.studies.design import LayoutOptions, design_layout
    from jaxwaiter.studies.plots import PAPER_T_E, crossing, plot_position_heatmap, plot_te_vs
    from jaxwaiter.studies.sweep import parse_range

    os.makedirs(args.out, exist_ok=True)
    skip = set(filter(None, args.skip.split(",")))
    scen = jw.load_scenario("paper").replace(N=args.N)
    info = {"N": args.N, "device": str(jax.devices()[0].device_kind), "n_devices": len(jax.devices())}
    print(f"paper studies, N = {args.N}, on {info['device']} x {info['n_devices']}", flush=True)

    if "mu0" not in skip:
        t0 = time.perf_counter()
        res = jw.sweep(scen, mu0=parse_range(args.mu0, "--mu0"), out=os.path.join(args.out, "sweep_mu0"), chunk_size=args.chunk)
        print(res.table(), flush=True)
        plot_te_vs(res, "mu0", os.path.join(args.out, "t_e_vs_mu0.png"))
        info["mu0_sweep"] = {"mu0": res.params["mu0"].tolist(), "t_e": res.t_e.tolist(), "status": res.status.tolist(),
                             "active": res.active, "seconds": time.perf_counter() - t0,
                             "mu0_at_paper_t_e": crossing(res.params["mu0"], res.t_e, PAPER_T_E)}
        print(f"t_e = {PAPER_T_E} s at mu0 = {info['mu0_sweep']['mu0_at_paper_t_e']}", flush=True)

    if "grid" not in skip:
        nx, ny = (int(x) for x in args.grid.split("x"))
        ext = np.asarray(scen.tray_extent)
        r0 = float(scen.cups.footprint_radius[0])
        xs = np.linspace(ext[0] + r0, ext[1] - r0, nx)
        ys = np.linspace(ext[2] + r0, 0.0, ny)
        t0 = time.perf_counter()
        res = jw.sweep(scen, {"x.cup1": xs, "y.cup1": ys}, out=os.path.join(args.out, "sweep_position_cup1"), chunk_size=args.chunk)
        print(res.table(), flush=True)
        plot_position_heatmap(res, "cup1", os.path.join(args.out, "t_e_over_position_cup1.png"), tray_extent=ext,
                              others={"cup2": np.asarray(scen.cups.position[1])})
        best = int(np.nanargmin(np.where(res.ok, res.t_e, np.nan)))
        info["position_sweep"] = {"x": res.params["x.cup1"].tolist(), "y": res.params["y.cup1"].tolist(), "t_e": res.t_e.tolist(),
                                  "status": res.status.tolist(), "seconds": time.perf_counter() - t0,
                                  "best": {"x": float(res.params["x.cup1"][best]), "y": float(res.params["y.cup1"][best]), "t_e": float(res.t_e[best])}}

    if "design" not in skip:
        lay = design_layout(scen, options=LayoutOptions(steps=args.design_steps, verbose=True))
        info["design"] = {"t_e_before": lay.t_e_before, "t_e_after": lay.t_e, "positions_before": lay.positions_before.tolist(),
                          "positions_after": lay.positions.tolist(), "seconds": lay.seconds, "steps": len(lay.history) - 1,
                          "status_after": int(lay.solution.status)}
        print(f"design: t_e {lay.t_e_before:.5f} -> {lay.t_e:.5f} s, positions {lay.positions.round(4).tolist()}", flush=True)
        with open(os.path.join(args.out, "layout.json"), "w") as fh:
            json.dump(info["design"] | {"history": lay.history}, fh, indent=1)

    with open(os.path.join(args.out, "studies.json"), "w") as fh:
        json.dump(info, fh, indent=1)
    print("wrote", os.path.join(args.out, "studies.json"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
