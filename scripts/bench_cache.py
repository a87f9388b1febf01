"""Benchmark: the CLI solve in a process with an empty program cache, then again in a second
process with the cache it left (time to the first iteration, load times). Prints a table and
writes JSON.

    python scripts/bench_cache.py [--scenario paper] [--N 150] [--runs 2] [--out bench_cache.json]

Each run is ``python -m jaxwaiter.cli solve SCENARIO --out TMP --no-plots`` with
``JAXWAITER_PROGRESS=on`` and a fresh ``JAXWAITER_CACHE_DIR`` shared by the runs; its stdout
is read line by line and time-stamped. "to first iteration" is measured from the line the CLI
prints right before it calls ``solve`` to the first iteration line.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time


def one_run(cmd: list[str], env: dict) -> dict:
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env, bufsize=1)
    stamps, lines = {}, []
    for line in proc.stdout:
        t = time.perf_counter() - t0
        lines.append(line.rstrip("\n"))
        if line.startswith("solving ") and "solve_called" not in stamps:
            stamps["solve_called"] = t
        if line.strip().startswith(("iter ", "outer ")) and "first_iteration" not in stamps:
            stamps["first_iteration"] = t
    rc = proc.wait()
    wall = time.perf_counter() - t0
    phases = [dict(name=m[1], seconds=float(m[2]), note=m[3] or "") for m in
              (re.match(r"^((?:tracing|compiling|loading) [^:]+): ([\d.]+) s(?: \((.*)\))?$", ln) for ln in lines) if m]
    return dict(
        rc=rc, wall_s=wall, to_first_iteration_s=stamps.get("first_iteration", float("nan")) - stamps.get("solve_called", float("nan")),
        trace_s=sum(p["seconds"] for p in phases if p["name"].startswith("tracing")),
        compile_or_load_s=sum(p["seconds"] for p in phases if not p["name"].startswith("tracing")),
        phases=phases, summary=next((ln for ln in lines if ln.startswith("programs:")), ""),
        t_e=next((ln.split()[1] for ln in lines if ln.startswith("t_e ")), ""),
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="paper")
    ap.add_argument("--N", type=int, default=None)
    ap.add_argument("--runs", type=int, default=2, help="processes in a row on one cache (the first starts empty)")
    ap.add_argument("--out", default="bench_cache.json")
    args = ap.parse_args()
    cache = tempfile.mkdtemp(prefix="jaxwaiter-bench-cache-")
    work = tempfile.mkdtemp(prefix="jaxwaiter-bench-out-")
    env = dict(os.environ, JAXWAITER_CACHE_DIR=cache, JAXWAITER_PROGRESS="on")
    cmd = [sys.executable, "-m", "jaxwaiter.cli", "solve", args.scenario, "--out", work, "--no-plots"]
    if args.N:
        cmd += ["--N", str(args.N)]
    runs = []
    try:
        for i in range(args.runs):
            runs.append(one_run(cmd, env))
            print(f"run {i + 1} done: {json.dumps({k: v for k, v in runs[-1].items() if k != 'phases'})}", flush=True)
    finally:
        shutil.rmtree(cache, ignore_errors=True)
        shutil.rmtree(work, ignore_errors=True)
    print(f"{'run':>4} {'rc':>3} {'trace s':>8} {'compile/load s':>15} {'to 1st iter s':>14} {'wall s':>8}  t_e     programs")
    for i, r in enumerate(runs):
        print(f"{i + 1:>4} {r['rc']:>3} {r['trace_s']:>8.1f} {r['compile_or_load_s']:>15.1f} {r['to_first_iteration_s']:>14.2f} "
              f"{r['wall_s']:>8.1f}  {r['t_e']}  {r['summary']}")
    with open(args.out, "w") as fh:
        json.dump(dict(scenario=args.scenario, N=args.N, command=" ".join(["jaxwaiter", *[("OUT" if c == work else c) for c in cmd[3:]]]), runs=runs), fh, indent=1)


if __name__ == "__main__":
    main()
