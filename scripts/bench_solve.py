"""Benchmark: jaxwaiter's solver against the paper's method (CasADi + Ipopt, multiple
shooting, RK4) on the same scenario, in one run. Prints a table and writes JSON.

    python scripts/bench_solve.py [--scenario paper] [--warm 5] [--out bench_solve.json]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import numpy as np  # noqa: E402

import jaxwaiter as jw  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="paper")
    ap.add_argument("--warm", type=int, default=5, help="number of warm (compiled) solves")
    ap.add_argument("--out", default="bench_solve.json")
    ap.add_argument("--ipopt-tol", type=float, default=1e-10)
    ap.add_argument("--skip-ipopt", action="store_true")
    ap.add_argument("--methods", default="ip,al", help="jaxwaiter methods to time, the first is the one compared (ip, al)")
    ap.add_argument("--N", type=int, default=None, help="override the number of intervals")
    ap.add_argument("--contact-model", choices=("coupled", "paper"), default=None,
                    help="override the scenario's contact model (both solvers use the same)")
    args = ap.parse_args()


    scen = jw.load_scenario(args.scenario)
    if args.N:
        scen = scen.replace(N=args.N)
    if args.contact_model:
        scen = scen.replace(contact_model=args.contact_model)
    res = {"scenario": args.scenario, "N": scen.N, "contact_model": scen.contact_model}
    print(f"{args.scenario}, N = {scen.N}, {scen.contact_model} contact model (jaxwaiter and CasADi alike)")
    methods = [m for m in args.methods.split(",") if m]
    for method in methods:
        opts = jw.SolverOptions(method=method)
        t0 = time.perf_counter()
        first = jw.solve(scen, options=opts)
        first_wall = time.perf_counter() - t0
        warm = []
        for _ in range(args.warm):
            t0 = time.perf_counter()
            sol = jw.solve(scen, options=opts)
            warm.append(time.perf_counter() - t0)
        # warm-started from its own optimum; the first call also pays the first dispatch of the
        # host-side roll-out of the warm start, so the later calls are the number
        ws_walls = []
        for _ in range(3):
            t0 = time.perf_counter()
            ws = jw.solve(scen, options=opts, init=sol)
            ws_walls.append(time.perf_counter() - t0)
        warm_started = statistics.median(ws_walls[1:])
        res["jaxwaiter" if method == methods[0] else f"jaxwaiter_{method}"] = {
            "method": method,
            "status": jw.Status(int(sol.status)).name,
            "t_e": float(sol.t_e),
            "compile_s": float(first.compile_time),
            "first_solve_s": first_wall,
            "warm_median_s": statistics.median(warm),
            "warm_all_s": warm,
            "outer_iterations": int(sol.outer_iterations),
            "newton_steps": int(sol.inner_iterations),
            "max_violation": float(sol.max_violation),
            "kkt": float(sol.kkt),
            "warm_started_from_own_optimum_s": warm_started,
            "warm_started_all_s": ws_walls,
            "warm_started_newton_steps": int(ws.inner_iterations),
            "warm_started_t_e": float(ws.t_e),
        }
        if method == methods[0]:
            compared = sol  # the solution Ipopt is compared with and warm-started from
    sol = compared
    if not args.skip_ipopt:
        from casadi_waiter import solve_ipopt

        init = {"t_e": float(sol.t_e) * 1.0, "q": np.asarray(sol.q), "qd": np.asarray(sol.qd), "qdd": np.asarray(sol.qdd), "u": np.asarray(sol.u)}
        # the paper's method from the same slow initial guess jaxwaiter starts from
        from jaxwaiter.solver.init import initial_guess
        from jaxwaiter.problem import physical
        import jax

        g = initial_guess(scen)
        n = scen.robot.n_joints
        ph = jax.vmap(lambda x: physical(x, n))(g.s)
        te0 = float(g.s[0, 3 * n])
        cold = {"t_e": te0, "q": np.asarray(ph.q), "qd": np.asarray(ph.qd), "qdd": np.asarray(ph.qdd), "u": np.asarray(g.v) / te0**3}
        ip = solve_ipopt(scen, x_init=cold, tol=args.ipopt_tol)
        ip_warm = solve_ipopt(scen, x_init=init, tol=args.ipopt_tol)
        res["ipopt"] = {k: v for k, v in ip.items() if k != "q"}
        res["ipopt_from_jaxwaiter_solution"] = {k: v for k, v in ip_warm.items() if k != "q"}
        res["t_e_relative_difference"] = (float(sol.t_e) - ip["t_e"]) / ip["t_e"]
        res["speed_ratio_ipopt_over_jaxwaiter_warm"] = ip["solve_time_s"] / res["jaxwaiter"]["warm_median_s"]
    print(f"{'':32s}{'t_e (s)':>12s}{'solve (s)':>12s}{'iters':>8s}{'status':>16s}")
    for key in [k for k in res if k.startswith("jaxwaiter")]:
        j = res[key]
        print(f"{'jaxwaiter ' + j['method'] + ' (warm median)':32s}{j['t_e']:12.6f}{j['warm_median_s']:12.3f}{j['newton_steps']:8d}{j['status']:>16s}")
        print(f"{'jaxwaiter ' + j['method'] + ' from own optimum':32s}{j['warm_started_t_e']:12.6f}{j['warm_started_from_own_optimum_s']:12.3f}{j['warm_started_newton_steps']:8d}")
        print(f"{'jaxwaiter ' + j['method'] + ' compile':32s}{'':12s}{j['compile_s']:12.1f}")
    if "ipopt" in res:
        for key, label in (("ipopt", "CasADi+Ipopt (cold)"), ("ipopt_from_jaxwaiter_solution", "CasADi+Ipopt (from jw)")):
            i = res[key]
            print(f"{label:32s}{i['t_e']:12.6f}{i['solve_time_s']:12.3f}{i['iterations']:8d}{str(i['return_status'])[:15]:>16s}")
        print(f"relative t_e difference (jaxwaiter - ipopt) / ipopt: {res['t_e_relative_difference']:+.2e}")
        print(f"speed ratio ipopt / jaxwaiter warm: {res['speed_ratio_ipopt_over_jaxwaiter_warm']:.2f}")
    with open(args.out, "w") as fh:
        json.dump(res, fh, indent=2)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
