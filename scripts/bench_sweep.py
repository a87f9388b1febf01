"""Benchmark: solves per second of a vmapped sweep against a Python loop of single solves.

    python scripts/bench_sweep.py                        # paper scenario, N = 150, batches 1,64,1024
    python scripts/bench_sweep.py --N 30 --batches 1,8,64 --max-seconds 600   # what a 2-core CPU affords

Both run in the same process on the same device: the loop calls ``jaxwaiter.solve`` (the host
wrapper, compiled once) case after case; the sweep calls ``jaxwaiter.sweep`` (one compiled
``jit(vmap(solve_jax))`` per batch size, sharded over every local device). The cases are the
paper scenario with mu0 spread over [0.3, 1.0]. Compile time is reported apart from the
timed runs (the timed run is the second call). A batch whose predicted time exceeds
``--max-seconds`` is skipped and reported as such. Prints a table and writes
``benchmarks/bench_sweep_<platform>_<devices>.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time

import numpy as np


def _device_name(jax) -> str:
    d = jax.devices()[0]
    if d.platform == "gpu":
        try:
            return subprocess.run(["nvidia-smi", "--query-gpu=name", "--format=csv,noheader"], capture_output=True, text=True).stdout.strip().splitlines()[0]
        except Exception:  # noqa: BLE001
            return d.device_kind
    return f"{platform.processor() or platform.machine()} ({os.cpu_count()} cores)"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--N", type=int, default=150)
    ap.add_argument("--batches", default="1,64,1024")
    ap.add_argument("--loop-cases", type=int, default=3, help="single solves in the Python-loop baseline")
    ap.add_argument("--max-seconds", type=float, default=1200.0, help="skip a batch predicted to take longer")
    ap.add_argument("--out", default=None)
    ap.add_argument("--batching", default=None, help="vmap or map (default: vmap on GPUs, map on CPUs)")
    args = ap.parse_args(argv)

    import jax

    import jaxwaiter as jw
    from jaxwaiter.studies.sweep import sweep

    scen = jw.load_scenario("paper").replace(N=args.N)
    dev = _device_name(jax)
    n_dev = len(jax.devices())
    print(f"device: {dev} x {n_dev} ({jax.devices()[0].platform}); paper scenario, N = {args.N}", flush=True)

    # baseline: a Python loop of single solves
    mus = np.linspace(0.3, 1.0, max(args.loop_cases, 1))
    t0 = time.perf_counter()
    first = jw.solve(jw.with_params(scen, {"mu0": mus[0]}))
    loop_compile = time.perf_counter() - t0 - float(first.solve_time)
    t0 = time.perf_counter()
    for mu in mus:
        s = jw.solve(jw.with_params(scen, {"mu0": mu}))
        jax.block_until_ready(s.t_e)
    loop_s = time.perf_counter() - t0
    loop_rate = len(mus) / loop_s
    print(f"python loop: {len(mus)} solves in {loop_s:.2f} s = {loop_rate:.3f} solves/s (compile {loop_compile:.0f} s)", flush=True)

    out = args.out or os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "benchmarks",
                                   f"bench_sweep_{jax.devices()[0].platform}_{n_dev}.json")
    os.makedirs(os.path.dirname(os.path.abspath(out)), exist_ok=True)

    def dump():  # after every batch, so that a run cut short keeps what it measured
        with open(out, "w") as fh:
            json.dump(dict(device=dev, n_devices=n_dev, platform=jax.devices()[0].platform, jax=jax.__version__, N=args.N,
                           loop=dict(cases=len(mus), seconds=loop_s, solves_per_s=loop_rate, compile_s=loop_compile),
                           batches=rows), fh, indent=1)

    rows = []
    dump()
    per_case = loop_s / len(mus)
    for b in [int(x) for x in args.batches.split(",")]:
        # on CPUs batching gains nothing: predict linearly and skip what cannot finish in time
        predicted = per_case * b / max(n_dev, 1)
        if rows and rows[-1]["status"] == "run":
            predicted = rows[-1]["seconds"] * b / rows[-1]["batch"]
        if jax.devices()[0].platform == "cpu" and predicted > args.max_seconds:
            rows.append(dict(batch=b, status=f"skipped (predicted {predicted:.0f} s > --max-seconds)", seconds=None, solves_per_s=None))
            print(f"batch {b}: skipped, predicted {predicted:.0f} s", flush=True)
            continue
        cases = {"mu0": np.linspace(0.3, 1.0, b)}
        t0 = time.perf_counter()
        sweep(scen, cases, chunk_size=b, batching=args.batching, progress=False)  # compile + first run
        first_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        res = sweep(scen, cases, chunk_size=b, batching=args.batching, progress=False)
        sec = time.perf_counter() - t0
        rate = b / sec
        rows.append(dict(batch=b, status="run", seconds=sec, first_call_s=first_s, compile_s=max(first_s - sec, 0.0),
                         solves_per_s=rate, speedup_vs_loop=rate / loop_rate, n_ok=int(res.ok.sum()),
                         newton_steps_max=int(res.iterations.max()), t_e_range=[float(np.nanmin(res.t_e)), float(np.nanmax(res.t_e))]))
        print(f"batch {b}: {sec:.2f} s = {rate:.3f} solves/s ({rate / loop_rate:.1f}x the loop), {int(res.ok.sum())}/{b} ok, "
              f"first call {first_s:.0f} s", flush=True)
        dump()

    print(f"\n{'batch':>7}{'seconds':>10}{'solves/s':>11}{'vs loop':>9}{'ok':>7}  status")
    print(f"{'loop':>7}{loop_s:>10.2f}{loop_rate:>11.3f}{1.0:>9.1f}{len(mus):>7}  {len(mus)} single solves")
    for r in rows:
        if r["status"] == "run":
            print(f"{r['batch']:>7}{r['seconds']:>10.2f}{r['solves_per_s']:>11.3f}{r['speedup_vs_loop']:>9.1f}{r['n_ok']:>7}  run")
        else:
            print(f"{r['batch']:>7}{'-':>10}{'-':>11}{'-':>9}{'-':>7}  {r['status']}")
    dump()
    print("wrote", out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
