"""Benchmark: solves per second of jaxwaiter's batched sweeps ('vmap' and 'pool' batching)
against a CasADi + Ipopt process pool (one Ipopt per CPU core) on the same machine, in one run.

    python scripts/bench_sweep.py --methods vmap,pool,ipopt         # paper scenario, N = 150, batches 64,1024,4096
    python scripts/bench_sweep.py --N 30 --batches 8,16 --queue 2 --ipopt-cases 4   # a small CPU run

Cases: the paper scenario with mu0 over [0.3, 1.0] crossed with ``--positions`` positions of
cup1 along the tray's x axis (neighbouring positions adjacent in the queue). For a batch size
B the sweep solves ``--queue`` x B cases: 'vmap' in chunks of B cases (a chunk iterates until
its slowest case stops), 'pool' with B lanes over the queue (a lane takes the next case as soon
as its own stops). Each is first called on one batch of cases (compiling its programs; the
reported compile time is that call less the batch's share of the timed run), then timed on
the whole queue. The Ipopt pool (``casadi_waiter.py``: the same problem, exact Hessian, MUMPS)
solves the first ``--ipopt-cases`` cases of the largest queue from jaxwaiter's initial guess
with one worker process per core; its solves/s counts the model build (CasADi bakes each
case's numbers into its graph) and the solve, and is also given for the solve alone.

Reported per method and batch: solves/s, the converged fraction (and converged or
acceptable), Newton iterations (median, max), compile time, t_e agreement with the other
methods on common cases. Prints a table and writes JSON (date, git commit, device and CPU)
to ``benchmarks/bench_sweep_<platform>_<date>_<commit>.json``.
"""

from __future__ import annotations

import argparse
import datetime
import json
import multiprocessing as mp
import os
import platform
import subprocess
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)


def _git_commit() -> str:
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True).stdout.strip() or "unknown"
    except OSError:
        return "unknown"


def _cpu_name() -> str:
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _device_name(jax) -> str:
    d = jax.devices()[0]
    if d.platform == "gpu":
        try:
            return subprocess.run(["nvidia-smi", "--query-gpu=name", "--format=csv,noheader"], capture_output=True,
                                  text=True).stdout.strip().splitlines()[0]
        except (OSError, IndexError):
            return d.device_kind
    return f"{_cpu_name()} ({os.cpu_count()} cores)"


def make_axes(n_cases: int, n_pos: int) -> dict:
    """mu0 over [0.3, 1.0] crossed with cup1's x position (the product has >= n_cases cases)."""
    n_mu = max(1, -(-n_cases // n_pos))
    return {"mu0": np.linspace(0.3, 1.0, n_mu), "x.cup1": np.linspace(0.06, 0.24, n_pos)}


def _stats(res, seconds: float) -> dict:
    st = np.asarray(res.status)
    it = np.asarray(res.iterations)
    return dict(cases=int(res.n_cases), seconds=seconds, solves_per_s=res.n_cases / seconds,
                converged=float(np.mean(st == 0)), converged_or_acceptable=float(np.mean(res.ok)),
                iterations_median=float(np.median(it)), iterations_max=int(it.max()),
                statuses={k: int(v) for k, v in zip(*np.unique([r["status"] for r in res.rows], return_counts=True))})


def run_jaxwaiter(scen, batching: str, batch: int, axes: dict, opts, lanes_iterations: int | None) -> tuple[dict, object]:
    """Compile on one batch, then time the whole queue; returns (stats, sweep result)."""
    from jaxwaiter.studies.sweep import make_cases, sweep

    cases = make_cases(axes)
    first = {k: v[:batch] for k, v in cases.items()}
    t0 = time.perf_counter()
    sweep(scen, first, product=False, chunk_size=batch, batching=batching, options=opts, progress=False)
    first_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    res = sweep(scen, cases, product=False, chunk_size=batch, batching=batching, options=opts, progress=False)
    sec = time.perf_counter() - t0
    out = _stats(res, sec)
    out.update(method=f"jaxwaiter {batching}", batch=batch, first_call_s=first_s,
               compile_s=max(first_s - sec * batch / res.n_cases, 0.0))
    return out, res


# --- the Ipopt process pool -----------------------------------------------------------------

def _ipopt_worker(job):
    """One case in a worker process: build the CasADi model of the case, solve from the guess."""
    sys.path.insert(0, HERE)
    import casadi_waiter as cw

    i, scen, s0, v0 = job
    n = scen.robot.n_joints
    t0 = time.perf_counter()
    model = cw.build(scen, float(s0[0, 3 * n]))
    build_s = time.perf_counter() - t0
    r = cw.solve(model, s0, v0)
    return dict(case=i, t_e=r["t_e"], success=r["success"], return_status=r["return_status"], iterations=r["iterations"],
                build_s=build_s, solve_s=r["solve_time_s"], max_violation=r["max_violation"])


def run_ipopt(scen, axes: dict, n_cases: int, processes: int) -> dict:
    """The first ``n_cases`` cases through ``processes`` Ipopt workers (spawned, one thread each)."""
    import jax

    from jaxwaiter.solver.init import initial_guess
    from jaxwaiter.studies.params import with_params
    from jaxwaiter.studies.sweep import make_cases

    cases = make_cases(axes)
    guess = jax.jit(initial_guess)
    jobs = []
    for i in range(min(n_cases, len(next(iter(cases.values()))))):
        sc = with_params(scen, {k: v[i] for k, v in cases.items()})
        g = guess(sc)
        host = jax.tree_util.tree_map(np.asarray, sc)  # workers never touch a JAX device
        jobs.append((i, host, np.asarray(g.s), np.asarray(g.v)))
    env_before = {k: os.environ.get(k) for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "JAX_PLATFORMS")}
    os.environ.update(OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1", MKL_NUM_THREADS="1", JAX_PLATFORMS="cpu")
    try:
        ctx = mp.get_context("spawn")
        t0 = time.perf_counter()
        with ctx.Pool(processes=processes) as pool:
            rows = pool.map(_ipopt_worker, jobs, chunksize=1)
        sec = time.perf_counter() - t0
    finally:
        for k, v in env_before.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
    it = np.array([r["iterations"] for r in rows])
    ok = np.array([r["success"] for r in rows])
    solve_total = sum(r["solve_s"] for r in rows)
    return dict(method=f"casadi+ipopt pool ({processes} processes)", batch=processes, cases=len(rows), seconds=sec,
                solves_per_s=len(rows) / sec, solves_per_s_solve_only=len(rows) * min(processes, len(rows)) / solve_total if solve_total > 0 else None,
                converged=float(ok.mean()), converged_or_acceptable=float(ok.mean()), iterations_median=float(np.median(it)),
                iterations_max=int(it.max()), build_s_median=float(np.median([r["build_s"] for r in rows])),
                solve_s_median=float(np.median([r["solve_s"] for r in rows])), compile_s=None, rows=rows)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--N", type=int, default=150, help="intervals of the paper scenario")
    ap.add_argument("--batches", default="64,1024,4096", help="batch sizes (vmap chunk = pool lanes)")
    ap.add_argument("--queue", type=int, default=4, help="cases per batch size = this x the batch")
    ap.add_argument("--positions", type=int, default=8, help="cup1 x positions crossed with the mu0 values")
    ap.add_argument("--methods", default="vmap,pool", help="which of vmap, pool, loop (single solves one after another), ipopt to run")
    ap.add_argument("--ipopt-cases", type=int, default=None, help="cases for the Ipopt pool (default: 2 per core)")
    ap.add_argument("--processes", type=int, default=None, help="Ipopt worker processes (default: all cores)")
    ap.add_argument("--max-iterations", type=int, default=200, help="interior-point iteration cap of every case")
    ap.add_argument("--out", default=None, help="JSON file (default: benchmarks/bench_sweep_<platform>_<date>_<commit>.json)")
    args = ap.parse_args(argv)
    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    bad = [m for m in methods if m not in ("vmap", "pool", "loop", "ipopt")]
    if bad:
        ap.error(f"--methods {args.methods!r}: {bad} unknown; use vmap, pool, loop, ipopt")

    import jax

    jax.config.update("jax_enable_x64", True)
    sys.path.insert(0, ROOT)
    import jaxwaiter as jw

    scen = jw.load_scenario("paper").replace(N=args.N)
    opts = jw.SolverOptions().with_ip(max_iterations=args.max_iterations)
    dev = _device_name(jax)
    cores = os.cpu_count() or 1
    processes = args.processes or cores
    batches = [int(x) for x in args.batches.split(",")]
    commit = _git_commit()
    date = datetime.date.today().isoformat()
    plat = jax.devices()[0].platform
    out = args.out or os.path.join(ROOT, "benchmarks", f"bench_sweep_{plat}_{date}_{commit}.json")
    print(f"device: {dev} ({plat}); CPU: {_cpu_name()} x {cores}; paper scenario, N = {args.N}, commit {commit}", flush=True)

    results = []
    te_by = {}

    def dump():
        os.makedirs(os.path.dirname(os.path.abspath(out)), exist_ok=True)
        with open(out, "w") as fh:
            json.dump(dict(date=date, commit=commit, device=dev, platform=plat, cpu=_cpu_name(), cpu_cores=cores,
                           jax=jax.__version__, scenario="paper", N=args.N, queue=args.queue, positions=args.positions,
                           max_iterations=args.max_iterations, results=results), fh, indent=1)

    for b in batches:
        axes = make_axes(args.queue * b, args.positions)
        for m in [m for m in methods if m != "ipopt"]:
            r, res = run_jaxwaiter(scen, m, b, axes, opts, None)
            te_by[(m, b)] = res.t_e
            results.append(r)
            print(f"{r['method']:>16} batch {b:5d}: {r['cases']} cases in {r['seconds']:.2f} s = {r['solves_per_s']:.3f} solves/s, "
                  f"converged {r['converged']:.3f}, iterations median {r['iterations_median']:.0f} max {r['iterations_max']}, "
                  f"compile {r['compile_s']:.0f} s", flush=True)
            dump()
        if ("vmap", b) in te_by and ("pool", b) in te_by:
            a, p = te_by[("vmap", b)], te_by[("pool", b)]
            both = np.isfinite(a) & np.isfinite(p)
            diff = float(np.max(np.abs(a[both] / p[both] - 1.0))) if both.any() else None
            results[-1]["t_e_max_rel_diff_vs_vmap"] = diff
            print(f"  pool vs vmap t_e: max relative difference {diff}", flush=True)
    if "ipopt" in methods:
        axes = make_axes(args.queue * max(batches), args.positions)
        r = run_ipopt(scen, axes, args.ipopt_cases or 2 * processes, processes)
        ref = next((te for (m, _), te in te_by.items() if m == "pool"), None)
        if ref is not None:
            te = np.array([x["t_e"] for x in r["rows"]])
            k = min(len(te), len(ref))
            both = np.isfinite(ref[:k]) & np.array([x["success"] for x in r["rows"]][:k])
            r["t_e_median_rel_diff_vs_pool"] = float(np.median(np.abs(te[:k][both] / ref[:k][both] - 1.0))) if both.any() else None
        results.append(r)
        print(f"{r['method']}: {r['cases']} cases in {r['seconds']:.2f} s = {r['solves_per_s']:.3f} solves/s "
              f"(build {r['build_s_median']:.2f} s + solve {r['solve_s_median']:.2f} s median per case), converged {r['converged']:.3f}, "
              f"iterations median {r['iterations_median']:.0f} max {r['iterations_max']}", flush=True)
        dump()

    print(f"\n{'method':>34}{'batch':>7}{'cases':>7}{'seconds':>10}{'solves/s':>10}{'conv.':>7}{'it med':>8}{'it max':>8}{'compile s':>11}")
    for r in results:
        comp = "-" if r.get("compile_s") is None else f"{r['compile_s']:.0f}"
        print(f"{r['method']:>34}{r['batch']:>7}{r['cases']:>7}{r['seconds']:>10.2f}{r['solves_per_s']:>10.3f}{r['converged']:>7.3f}"
              f"{r['iterations_median']:>8.0f}{r['iterations_max']:>8}{comp:>11}")
    dump()
    print("wrote", out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
