"""Benchmark: cases per second of a sweep on a local Ray cluster with 1 and 2 workers, against
the same sweep in one process.

    python scripts/bench_cluster.py                       # paper scenario, N = 30, 24 cases, chunks of 2
    python scripts/bench_cluster.py --N 150 --cases 64 --workers 1,2,4
    python scripts/bench_cluster.py --scenario spinner --cases 64 --chunk-size 4   # the tests' one-joint arm, N = 16

The process first runs the sweep by itself (``cluster=None``; this also fills the persistent
compilation cache, so the workers load the solver instead of compiling it), then starts one
local Ray instance (``ray.init(num_cpus=max(workers))``) and runs the same sweep with 1, 2, ...
CPU workers. Every run writes its rows to a fresh directory; a thread watches ``rows.jsonl`` and
records when each row lands, which gives the time to the first rows (worker start, the
program loaded from the cache, the first chunk) and the steady rate from the first written chunk
to the last. Prints a table and writes ``benchmarks/bench_cluster_<date>_<commit>.json`` with
the commit, date, CPU and Ray version. Needs the ``cluster`` extra.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import subprocess
import sys
import tempfile
import threading
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _commit() -> str:
    try:
        return subprocess.run(["git", "-C", ROOT, "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=False).stdout.strip() or "unknown"
    except OSError:
        return "unknown"


def _cpu() -> str:
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return f"{line.split(':', 1)[1].strip()} ({os.cpu_count()} cores)"
    except OSError:
        pass
    return f"{platform.processor() or platform.machine()} ({os.cpu_count()} cores)"


def _timed_sweep(run) -> dict:
    """Run ``run(out)`` and return its wall time and the times at which rows.jsonl grew."""
    out = tempfile.mkdtemp(prefix="bench-cluster-")
    path = os.path.join(out, "rows.jsonl")
    stamps, stop = [], threading.Event()

    def watch():
        seen = 0
        while not stop.is_set():
            if os.path.exists(path):
                with open(path) as fh:
                    n = sum(1 for line in fh if line.endswith("\n"))
                if n > seen:
                    stamps.append((time.perf_counter() - t0, n))
                    seen = n
            time.sleep(0.005)

    t0 = time.perf_counter()
    th = threading.Thread(target=watch, daemon=True)
    th.start()
    res = run(out)
    wall = time.perf_counter() - t0
    time.sleep(0.05)
    stop.set()
    th.join()
    (t_first, n_first), (t_last, n_last) = stamps[0], stamps[-1]
    steady = (n_last - n_first) / (t_last - t_first) if t_last > t_first else None
    return dict(seconds=wall, cases_per_s=res.n_cases / wall, first_rows_s=t_first, first_rows=n_first,
                steady_cases_per_s=steady, n_ok=int(res.ok.sum()), t_e=res.t_e.tolist())


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="paper", help="built-in name, scenario TOML file, or 'spinner' (the one-joint arm of tests/test_cluster.py)")
    ap.add_argument("--N", type=int, default=None, help="number of intervals (default: 30 for built-in scenarios, else the file's)")
    ap.add_argument("--cases", type=int, default=24, help="mu0 values spread over [0.3, 1.0]")
    ap.add_argument("--chunk-size", type=int, default=2)
    ap.add_argument("--workers", default="1,2", help="worker counts of the Ray runs")
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)

    import jax
    import ray

    import jaxwaiter as jw
    from jaxwaiter.studies.cluster import ClusterOptions
    from jaxwaiter.scenario.scenario import BUILTIN_SCENARIOS
    from jaxwaiter.studies.sweep import sweep

    workers = [int(w) for w in args.workers.split(",")]
    if args.scenario == "spinner":  # the cheap one-joint arm of the tests, written to a scratch folder
        sys.path.insert(0, os.path.join(ROOT, "tests"))
        from test_cluster import SPINNER_TOML, SPINNER_URDF

        d = tempfile.mkdtemp(prefix="bench-cluster-spinner-")
        with open(os.path.join(d, "spinner.urdf"), "w") as fh:
            fh.write(SPINNER_URDF)
        with open(os.path.join(d, "spinner.toml"), "w") as fh:
            fh.write(SPINNER_TOML)
        args.scenario = os.path.join(d, "spinner.toml")
    scen = jw.load_scenario(args.scenario)
    if args.N is not None or args.scenario in BUILTIN_SCENARIOS:
        scen = scen.replace(N=args.N or 30)
    name = os.path.splitext(os.path.basename(args.scenario))[0]
    mus = np.linspace(0.3, 1.0, args.cases)
    date = datetime.date.today().isoformat()
    commit = _commit()
    info = dict(date=date, commit=commit, cpu=_cpu(), jax=jax.__version__, ray=ray.__version__, python=sys.version.split()[0],
                scenario=name, N=scen.N, cases=args.cases, chunk_size=args.chunk_size)
    print(f"{info['cpu']}; jax {jax.__version__}, ray {ray.__version__}; {name} N = {scen.N}, {args.cases} cases, chunks of {args.chunk_size}",
          flush=True)

    runs = []
    t0 = time.perf_counter()
    sweep(scen, mu0=mus[:1], chunk_size=1, progress=False)  # compile once (the persistent cache serves the workers)
    info["compile_s"] = time.perf_counter() - t0
    r = _timed_sweep(lambda out: sweep(scen, mu0=mus, chunk_size=args.chunk_size, out=out, progress=False))
    runs.append(dict(engine="one process", workers=1, **r))
    print(f"one process: {r['seconds']:.1f} s, {r['cases_per_s']:.3f} cases/s", flush=True)

    ray.init(num_cpus=max(workers), include_dashboard=False, logging_level="WARNING")
    try:
        for w in workers:
            opts = ClusterOptions(address="auto", cpu_workers=w)
            r = _timed_sweep(lambda out, opts=opts: sweep(scen, mu0=mus, chunk_size=args.chunk_size, out=out, progress=False, cluster=opts))
            dev = float(np.nanmax(np.abs(np.array(r["t_e"], dtype=float) - np.array(runs[0]["t_e"], dtype=float)) / np.array(runs[0]["t_e"], dtype=float)))
            runs.append(dict(engine="ray", workers=w, max_rel_dev_t_e=dev, **r))
            print(f"ray, {w} workers: {r['seconds']:.1f} s, {r['cases_per_s']:.3f} cases/s (steady {r['steady_cases_per_s'] or float('nan'):.3f}), "
                  f"first rows after {r['first_rows_s']:.1f} s; t_e equal to one process within {dev:.1e}", flush=True)
    finally:
        ray.shutdown()

    head = f"{'engine':<12}{'workers':>8}{'seconds':>9}{'cases/s':>9}{'steady cases/s':>16}{'first rows s':>14}{'ok':>5}"
    lines = [head]
    for r in runs:
        st = f"{r['steady_cases_per_s']:.3f}" if r["steady_cases_per_s"] else "-"
        lines.append(f"{r['engine']:<12}{r['workers']:>8}{r['seconds']:>9.1f}{r['cases_per_s']:>9.3f}{st:>16}{r['first_rows_s']:>14.1f}"
                     f"{r['n_ok']:>5}")
    table = "\n".join(lines)
    print("\n" + table)
    out = args.out or os.path.join(ROOT, "benchmarks", f"bench_cluster_{date}_{commit}.json")
    with open(out, "w") as fh:
        json.dump(dict(**info, runs=[{k: v for k, v in r.items() if k != "t_e"} for r in runs], table=table), fh, indent=1)
    print("wrote", os.path.relpath(out, ROOT))
    return 0


if __name__ == "__main__":
    sys.exit(main())
