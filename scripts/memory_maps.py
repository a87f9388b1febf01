"""Benchmark: memory mappings of one process that runs every study in turn.

    python scripts/memory_maps.py --N 30                    # the sequence at N = 30
    python scripts/memory_maps.py --N 150 --json benchmarks/memory_maps_N150.json

XLA's CPU backend maps every compiled kernel separately, and Linux aborts a process that
passes ``vm.max_map_count`` (65,530 by default). This script runs, in one process: solve
paper, solve ur5e, solve panda, a sweep of the paper scenario over mu0, d t_e*/d scenario
(``optimal_time_gradient``) of the paper scenario, ``design_layout`` of the paper scenario,
and the paper solve once more (its programs reloaded where the bounded program cache dropped
them). After each step it records the lines of ``/proc/self/maps``, the largest count a
background sampler saw during the step (every 0.2 s), the compile seconds, and the program
cache's state (``jaxwaiter._cache.info``). Prints a table and writes JSON (``--json``).
Exit status 1 if the count reached ``--fail-above``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import threading
import time


class _Sampler(threading.Thread):
    def __init__(self, count, period: float = 0.2):
        super().__init__(daemon=True)
        self.count, self.period, self.peak, self.stop = count, period, 0, threading.Event()

    def run(self):
        while not self.stop.is_set():
            self.peak = max(self.peak, self.count() or 0)
            self.stop.wait(self.period)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--N", type=int, default=30, help="shooting intervals of every scenario")
    ap.add_argument("--sweep-cases", type=int, default=2, help="mu0 values of the sweep")
    ap.add_argument("--design-steps", type=int, default=3, help="design_layout steps")
    ap.add_argument("--json", default=None, help="write the rows here")
    ap.add_argument("--limit-above-start", type=int, default=None,
                    help="keep the program cache under this many mappings more than the process has at start "
                         "(sets JAXWAITER_MAP_LIMIT; default: vm.max_map_count or the JAXWAITER_MAP_LIMIT given)")
    ap.add_argument("--fail-above", type=int, default=None, help="exit 1 if the mapping count reached this")
    args = ap.parse_args(argv)

    import jax

    jax.config.update("jax_enable_x64", True)
    import numpy as np

    import jaxwaiter as jw
    from jaxwaiter import _cache
    from jaxwaiter._pytree import replace
    from jaxwaiter.studies.sensitivities import optimal_time_gradient

    opts = jw.SolverOptions()
    scen = {name: replace(jw.load_scenario(name), N=args.N) for name in ("paper", "ur5e", "panda")}

    def timed_solve(name):
        sol = jw.solve(scen[name], options=opts)
        return dict(status=jw.Status(int(sol.status)).name.lower(), t_e=float(sol.t_e), compile_s=float(sol.compile_time))

    def do_sweep():
        res = jw.sweep(scen["paper"], mu0=np.linspace(0.4, 0.6, args.sweep_cases), options=opts, progress=False)
        return dict(status=",".join(r["status"] for r in res.rows), t_e=float(np.nanmin(res.t_e)))

    def do_gradient():
        sol, g = optimal_time_gradient(scen["paper"], opts)
        return dict(status=jw.Status(int(sol.status)).name.lower(), t_e=float(sol.t_e),
                    dte_dmu0=np.asarray(g.cups.mu0).round(6).tolist())

    def do_design():
        res = jw.design_layout(scen["paper"], options=jw.LayoutOptions(steps=args.design_steps), solver_options=opts)
        return dict(status=jw.Status(int(res.solution.status)).name.lower(), t_e=float(res.t_e))

    steps = [
        ("solve paper", lambda: timed_solve("paper")),
        ("solve ur5e", lambda: timed_solve("ur5e")),
        ("solve panda", lambda: timed_solve("panda")),
        ("sweep paper mu0", do_sweep),
        ("d t_e*/d scenario", do_gradient),
        ("design_layout", do_design),
        ("solve paper again", lambda: timed_solve("paper")),
    ]
    rows = []
    start = _cache.map_count()
    if args.limit_above_start is not None:
        os.environ["JAXWAITER_MAP_LIMIT"] = str(start + args.limit_above_start)
    print(f"N = {args.N}; mapping budget {_cache.info()['budget']} (limit {_cache.map_limit()}); at start {start} mappings", flush=True)
    head = f"{'step':<20}{'maps after':>11}{'peak':>8}{'programs':>9}{'dropped':>8}{'seconds':>9}  result"
    print(head, flush=True)
    failed = False
    for label, fn in steps:
        sampler = _Sampler(_cache.map_count)
        sampler.start()
        t0 = time.perf_counter()
        out = fn()
        seconds = time.perf_counter() - t0
        sampler.stop.set()
        sampler.join()
        info = _cache.info()
        row = dict(step=label, maps=info["maps"], peak=max(sampler.peak, info["maps"] or 0), seconds=round(seconds, 2),
                   programs=info["programs"], program_maps=info["program_maps"], dropped=info["dropped"],
                   largest_program=info["largest"], **out)
        rows.append(row)
        print(f"{label:<20}{row['maps']:>11}{row['peak']:>8}{row['programs']:>9}{row['dropped']:>8}{seconds:>9.1f}  "
              f"{out.get('status')} t_e {out.get('t_e'):.4f}" + (f" compile {out['compile_s']:.1f} s" if "compile_s" in out else ""),
              flush=True)
        if args.fail_above is not None and row["peak"] >= args.fail_above:
            failed = True
    peak = max(r["peak"] for r in rows)
    print(f"largest count {peak}; largest program {rows[-1]['largest_program']} mappings", flush=True)
    if args.json:
        os.makedirs(os.path.dirname(os.path.abspath(args.json)), exist_ok=True)
        with open(args.json, "w") as fh:
            json.dump(dict(N=args.N, map_limit=_cache.map_limit(), budget=_cache.info()["budget"], start=start,
                           peak=peak, platform=jax.default_backend(), rows=rows), fh, indent=1)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
