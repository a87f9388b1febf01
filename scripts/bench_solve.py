"""Benchmark: jaxwaiter's solver against CasADi + Ipopt (``casadi_waiter.py``: the same problem,
exact Hessian, MUMPS) on several built-in scenarios, in one run, both from jaxwaiter's initial
guess. Ipopt runs with the slip and tip rows in both forms of the model (squares, jaxwaiter's;
norms): the faster is the baseline of the ratios. Prints a table and writes JSON (date, commit,
hardware, per-scenario results).

    python scripts/bench_solve.py [--scenarios paper,ur5e] [--N 150] [--warm 5] [--ipopt-runs 3]
                                  [--out benchmarks/bench_solve_<date>.json]
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import statistics
import subprocess
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import numpy as np  # noqa: E402

import jaxwaiter as jw  # noqa: E402


def hardware() -> dict:
    """CPU model and core count of this machine."""
    model = platform.processor() or "unknown"
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    model = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return {"cpu": model, "cores": os.cpu_count(), "platform": platform.platform(), "load_average_1min": os.getloadavg()[0]}


def git_commit() -> str:
    """Commit of the checkout the script runs from ('unknown' outside git)."""
    try:
        root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
        return subprocess.run(["git", "-C", root, "rev-parse", "HEAD"], capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def bench_jaxwaiter(scen, warm: int) -> tuple[dict, object]:
    """Compile time (first call less the solve), warm solve times and the solution."""
    t0 = time.perf_counter()
    first = jw.solve(scen)
    first_wall = time.perf_counter() - t0
    walls = []
    for _ in range(warm):
        t0 = time.perf_counter()
        sol = jw.solve(scen)
        walls.append(time.perf_counter() - t0)
    med = statistics.median(walls)
    steps = int(sol.inner_iterations)
    return {
        "status": jw.Status(int(sol.status)).name,
        "t_e": float(sol.t_e),
        "compile_s": float(first.compile_time),
        "first_call_s": first_wall,
        "warm_median_s": med,
        "warm_all_s": walls,
        "iterations": steps,
        "outer_iterations": int(sol.outer_iterations),
        "per_iteration_s": med / max(steps, 1),
        "max_violation": float(sol.max_violation),
        "kkt": float(sol.kkt),
    }, sol


def bench_ipopt(scen, runs: int, **ipopt_options) -> dict:
    """Build the CasADi model once, then solve it ``runs`` times from jaxwaiter's initial guess."""
    import jax

    import casadi_waiter as cw
    from jaxwaiter.solver.init import initial_guess

    g = jax.jit(initial_guess)(scen)
    n = scen.robot.n_joints
    s0, v0 = np.asarray(g.s), np.asarray(g.v)
    model = cw.build(scen, float(s0[0, 3 * n]), **ipopt_options)
    results = [cw.solve(model, s0, v0) for _ in range(runs)]
    r = results[-1]
    wall = statistics.median(x["solve_time_s"] for x in results)
    return {
        "options": ipopt_options,
        "return_status": r["return_status"],
        "success": r["success"],
        "t_e": r["t_e"],
        "build_s": model.build_s,
        "solve_median_s": wall,
        "solve_all_s": [x["solve_time_s"] for x in results],
        "iterations": r["iterations"],
        "per_iteration_s": wall / max(r["iterations"], 1),
        "function_eval_s": r["function_eval_s"],
        "max_violation": r["max_violation"],
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", default="paper,ur5e", help="comma-separated built-in scenarios")
    ap.add_argument("--N", type=int, default=150, help="number of intervals (0: the scenario's own)")
    ap.add_argument("--warm", type=int, default=5, help="number of warm (compiled) jaxwaiter solves")
    ap.add_argument("--ipopt-runs", type=int, default=3, help="number of Ipopt solves of the built model")
    ap.add_argument("--ipopt-tol", type=float, default=1e-8)
    ap.add_argument("--mu-strategy", default="adaptive", choices=("adaptive", "monotone"))
    ap.add_argument("--out", default=None, help="JSON file (default benchmarks/bench_solve_<date>.json)")
    ap.add_argument("--contact-model", choices=("coupled", "paper"), default=None,
                    help="override the scenarios' contact model (both solvers use the same; the JSON says which)")
    args = ap.parse_args()
    if args.warm < 1 or args.ipopt_runs < 1:
        ap.error(f"--warm {args.warm} / --ipopt-runs {args.ipopt_runs}: both must be >= 1")
    today = datetime.date.today().isoformat()
    out = args.out or os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "benchmarks", f"bench_solve_{today}.json")
    res = {"date": today, "git_commit": git_commit(), "hardware": hardware(), "scenarios": {}}
    for name in [s for s in args.scenarios.split(",") if s]:
        scen = jw.load_scenario(name)
        if args.N:
            scen = scen.replace(N=args.N)
        if args.contact_model:
            scen = scen.replace(contact_model=args.contact_model)
        jwr, _ = bench_jaxwaiter(scen, args.warm)
        # the baseline is Ipopt's faster form of the cup rows (the same feasible set)
        forms = {rows: bench_ipopt(scen, args.ipopt_runs, tol=args.ipopt_tol, mu_strategy=args.mu_strategy, cup_rows=rows)
                 for rows in ("squares", "norms")}
        ipr = min(forms.values(), key=lambda r: r["solve_median_s"] if r["success"] else np.inf)
        res["scenarios"][name] = {
            "N": int(scen.N),
            "n_joints": int(scen.robot.n_joints),
            "n_cups": int(scen.n_cups),
            "contact_model": scen.contact_model,
            "jaxwaiter": jwr,
            "ipopt": ipr,
            "ipopt_by_cup_rows": forms,
            "t_e_relative_difference": (jwr["t_e"] - ipr["t_e"]) / ipr["t_e"],
            "speed_ratio_ipopt_over_jaxwaiter": ipr["solve_median_s"] / jwr["warm_median_s"],
            "per_iteration_ratio": ipr["per_iteration_s"] / jwr["per_iteration_s"],
        }
        print(f"{name}: done", flush=True)
    hw = res["hardware"]
    print(f"\n{hw['cpu']}, {hw['cores']} cores, commit {res['git_commit'][:10]}, {today}")
    head = f"{'scenario':10s}{'solver':12s}{'t_e (s)':>14s}{'solve (s)':>11s}{'iters':>7s}{'s/iter':>9s}{'compile/build (s)':>19s}{'status':>18s}"
    print(head)
    for name, r in res["scenarios"].items():
        j, i = r["jaxwaiter"], r["ipopt"]
        print(f"{name:10s}{'jaxwaiter':12s}{j['t_e']:14.9f}{j['warm_median_s']:11.3f}{j['iterations']:7d}{j['per_iteration_s']:9.4f}{j['compile_s']:19.1f}{j['status']:>18s}")
        for rows, f in r["ipopt_by_cup_rows"].items():
            tag = f"Ipopt {rows[0]}" + ("*" if f is i else "")
            print(f"{'':10s}{tag:12s}{f['t_e']:14.9f}{f['solve_median_s']:11.3f}{f['iterations']:7d}{f['per_iteration_s']:9.4f}{f['build_s']:19.1f}{f['return_status'][:17]:>18s}")
        print(f"{'':10s}t_e rel. diff {r['t_e_relative_difference']:+.1e}; Ipopt / jaxwaiter: solve {r['speed_ratio_ipopt_over_jaxwaiter']:.1f}x, "
              f"per iteration {r['per_iteration_ratio']:.1f}x")
    print("Ipopt s / n: slip and tip rows as squares (jaxwaiter's) / as norms; * the baseline (the faster)")
    with open(out, "w") as fh:
        json.dump(res, fh, indent=2)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
