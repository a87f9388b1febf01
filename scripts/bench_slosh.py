"""Benchmark: the rigid optimum against the slosh-aware optimum (``jaxwaiter.liquid.slosh_ocp``:
the filled cup's slosh states as shooting states of the interior point) on the paper scenario,
at several N: compile times (first call), warm solve times (median of ``--warm`` calls after
it), iterations, KKT residuals, t_e, and the highest free surface at the wall (the mechanical
models of the frequency band along each optimum, incl. the free oscillation after the stop)
against the rim. Prints a table and writes JSON (date, commit, hardware, per-N results).

    python scripts/bench_slosh.py [--N 150,50] [--fill 0.05] [--margin 0.005] [--warm 3]
                                  [--omega-scales 0.90,0.95,1.0] [--gain-scale G]
                                  [--max-iterations 600] [--out benchmarks/bench_slosh_<date>.json]
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import statistics
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402

import jaxwaiter as jw  # noqa: E402
from bench_solve import git_commit, hardware  # noqa: E402
from jaxwaiter.liquid import slosh_ocp as so  # noqa: E402
from jaxwaiter.liquid.slosh_model import simulate  # noqa: E402
from jaxwaiter.liquid.slosh_options import SloshOptions  # noqa: E402


def rigid_rim_max(prob, sol, substeps: int) -> float:
    """Highest surface at the wall (m) of the band's mechanical models along a rigid solution's nodes."""
    from jaxwaiter.problem import joint_physical
    from jaxwaiter.liquid.trajectory import specific_force

    p = prob.dynamics.params
    s = jnp.asarray(sol.s)
    te = s[0, -1]
    drive = jnp.stack([specific_force(p.robot, *joint_physical(prob.filled, x)[:3], p.r_slosh) for x in s])
    z = jax.vmap(lambda md: simulate(md, drive, te / (s.shape[0] - 1), substeps=substeps))(prob.models)
    return so.band_rim_max(prob.models, z)


def timed(fn, warm: int):
    t0 = time.perf_counter()
    first = fn()
    first_wall = time.perf_counter() - t0
    walls = []
    out = first
    for _ in range(warm):
        t0 = time.perf_counter()
        out = fn()
        walls.append(time.perf_counter() - t0)
    return first, out, first_wall, walls


def bench(N: int, fill: float, margin: float, warm: int, substeps: int, slosh: SloshOptions, opts) -> dict:
    scen = jw.load_scenario("paper").replace(N=N)
    prob = so.slosh_problem(scen, fill, margin=margin, substeps=substeps, slosh=slosh)
    r_first, rigid, r_wall0, r_walls = timed(lambda: jw.solve(prob.filled), warm)
    a_first, aware, a_wall0, a_walls = timed(
        lambda: so.solve_slosh_aware(scen, fill, rigid, margin=margin, substeps=substeps, options=opts, slosh=slosh), warm)
    sol = aware.solution
    _, written = so.as_solution(scen, fill, aware, margin=margin, slosh=slosh)  # what ``jaxwaiter solve --fill`` writes
    r_med, a_med = statistics.median(r_walls), statistics.median(a_walls)
    return {
        "N": N,
        "rigid": {"status": rigid.message, "t_e": float(rigid.t_e), "kkt": float(rigid.kkt), "max_violation": float(rigid.max_violation),
                  "iterations": int(rigid.inner_iterations), "first_call_s": r_wall0, "compile_s": float(r_first.compile_time),
                  "solve_s": float(rigid.solve_time), "warm_wall_s": r_walls, "warm_wall_median_s": r_med,
                  "rim_max_m": rigid_rim_max(prob, rigid, substeps)},
        "slosh_aware": {"status": sol.message, "t_e": aware.t_e, "kkt": aware.kkt, "max_violation": aware.max_violation,
                        "iterations": aware.nit, "first_call_s": a_wall0, "compile_s": float(a_first.solution.compile_time),
                        "solve_s": aware.solve_time, "warm_wall_s": a_walls, "warm_wall_median_s": a_med, "rim_max_m": aware.rim_max,
                        "reason": sol.reason, "written_status": written.message,
                        "written_max_violation": float(written.max_violation)},
        "time_ratio_warm": a_med / r_med,
        "rim_limit_m": prob.model.h_cup - margin,
        "h_cup_m": prob.model.h_cup,
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--N", default="150,50")
    ap.add_argument("--fill", type=float, default=0.05)
    ap.add_argument("--margin", type=float, default=0.005)
    ap.add_argument("--warm", type=int, default=3)
    ap.add_argument("--substeps", type=int, default=4)
    ap.add_argument("--omega-scales", default=None, help="frequency / theory of each model (default: SloshOptions')")
    ap.add_argument("--gain-scale", type=float, default=None, help="rim gain / theory (default: the calibrated one)")
    ap.add_argument("--max-iterations", type=int, default=600, help="interior-point iteration cap of the slosh-aware solve")
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    kw = {} if args.omega_scales is None else {"omega_scales": tuple(float(x) for x in args.omega_scales.split(","))}
    slosh = SloshOptions(gain_scale=args.gain_scale, max_iterations=args.max_iterations, **kw)
    opts = jw.SolverOptions()
    rows = []
    for n in (int(x) for x in args.N.split(",")):
        r = bench(n, args.fill, args.margin, args.warm, args.substeps, slosh, opts)
        rows.append(r)
        print(json.dumps(r), flush=True)
    date = datetime.date.today().isoformat()
    commit = git_commit()
    out = args.out or os.path.join("benchmarks", f"bench_slosh_cpu_{date}_{commit[:7]}.json")
    with open(out, "w") as fh:
        json.dump({"date": date, "commit": commit, "hardware": hardware(), "fill_m": args.fill, "margin_m": args.margin,
                   "substeps": args.substeps, "warm_calls": args.warm, "omega_scales": list(slosh.omega_scales),
                   "gain_scale": slosh.gain_at(args.fill), "max_iterations": args.max_iterations, "results": rows}, fh, indent=1)
    print(f"\n{'N':>4} {'problem':>12} {'status':>10} {'iter':>5} {'t_e (s)':>10} {'kkt':>9} {'compile (s)':>11} {'warm (s)':>9} {'rim max (mm)':>12}")
    for r in rows:
        for name in ("rigid", "slosh_aware"):
            d = r[name]
            print(f"{r['N']:>4} {name:>12} {d['status'][:10]:>10} {d['iterations']:>5} {d['t_e']:>10.5f} {d['kkt']:>9.1e} {d['compile_s']:>11.1f} "
                  f"{d['warm_wall_median_s']:>9.2f} {d['rim_max_m'] * 1e3:>12.2f}")
        print(f"{'':>4} slosh-aware / rigid warm time: {r['time_ratio_warm']:.2f}x; rim limit {r['rim_limit_m'] * 1e3:.1f} mm "
              f"(rim {r['h_cup_m'] * 1e3:.0f} mm)")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
