"""Time of one Newton step's linear algebra (``factorize`` then ``back_substitute``): the
sequential Riccati sweep (``riccati.py``) against the parallel-in-time associative scans
(``riccati_parallel.py``), compiled, on a batch of independent problems (vmap), for the paper
arm's sizes (ns = 3 n + 1 = 19 states, nv = 6 controls, the triple integrator's A and B).
Prints a table and writes JSON (date, commit, device, one row per case).

    python scripts/bench_riccati.py [--N 30 150 600] [--batch 1 64 1024] [--dtype float64 float32]

Needs only jax and numpy: the two modules are loaded without the package's ``__init__``.
Cases whose estimated memory exceeds ``--max-gib`` are skipped (and listed as such).
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import pathlib
import statistics
import subprocess
import sys
import time
import types

import jax
import jax.numpy as jnp
import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
for _name, _path in (("jaxwaiter", ROOT / "jaxwaiter"), ("jaxwaiter.solver", ROOT / "jaxwaiter" / "solver")):
    if _name not in sys.modules:  # namespace stubs: the package's __init__ (and its imports) not run
        _mod = types.ModuleType(_name)
        _mod.__path__ = [str(_path)]
        sys.modules[_name] = _mod
jax.config.update("jax_enable_x64", True)

from jaxwaiter.solver import riccati, riccati_parallel  # noqa: E402

N_DOF = 6
NS, NV, N_FIXED = 3 * N_DOF + 1, N_DOF, 3 * N_DOF


def integrator(n: int, n_stages: int):
    """A [3n+1, 3n+1], B [3n+1, n] of the normalised triple integrator with t_e a constant state."""
    d = 1.0 / n_stages
    eye, z = np.eye(n), np.zeros((n, n))
    a = np.block([[eye, d * eye, d * d / 2 * eye], [z, eye, d * eye], [z, z, eye]])
    a = np.pad(a, ((0, 1), (0, 1)))
    a[-1, -1] = 1.0
    b = np.concatenate([d**3 / 6 * eye, d * d / 2 * eye, d * eye, np.zeros((1, n))])
    return a, b


def problems(batch: int, n_stages: int, dtype, seed: int = 0):
    """``batch`` random well-conditioned stage-wise models (positive definite stage Hessians)."""
    rng = np.random.default_rng(seed)
    h = rng.normal(size=(batch, n_stages + 1, NS + NV, NS + NV)) / np.sqrt(NS + NV)
    h = h @ np.swapaxes(h, -1, -2) + 0.5 * np.eye(NS + NV)
    cast = lambda x: jnp.asarray(x, dtype)  # noqa: E731
    model = riccati.QuadraticModel(cast(h[:, :, :NS, :NS]), cast(h[:, :-1, :NS, NS:]), cast(h[:, :-1, NS:, NS:]),
                                   cast(rng.normal(size=(batch, n_stages + 1, NS))), cast(rng.normal(size=(batch, n_stages, NV))))
    return model, cast(0.1 * rng.normal(size=(batch, n_stages, NS))), cast(rng.normal(size=(batch, N_FIXED)))


def step_fn(mod, a, b):
    def step(model, defects, ds0_fixed):
        reg_v, reg_free = jnp.full((NV,), 1e-3, a.dtype), jnp.full((NS - N_FIXED,), 1e-3, a.dtype)
        fac = mod.factorize(model, a, b, N_FIXED, reg_v, reg_free)
        return mod.back_substitute(fac, model.g_s, model.g_v, a, b, defects, ds0_fixed, N_FIXED)

    return jax.jit(jax.vmap(step))


def time_it(fn, args, repeats: int):
    t0 = time.perf_counter()
    exe = fn.lower(*args).compile()
    compile_s = time.perf_counter() - t0
    out = jax.block_until_ready(exe(*args))
    runs = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(exe(*args))
        runs.append(time.perf_counter() - t0)
    return out, compile_s, 1e3 * statistics.median(runs)


def commit() -> str:
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--N", type=int, nargs="+", default=[30, 150, 600], help="numbers of stages")
    ap.add_argument("--batch", type=int, nargs="+", default=[1, 64, 1024], help="problems solved at once (vmap)")
    ap.add_argument("--dtype", nargs="+", default=["float64", "float32"], choices=["float64", "float32"])
    ap.add_argument("--repeats", type=int, default=10, help="timed runs per case (median reported)")
    ap.add_argument("--max-gib", type=float, default=16.0, help="skip cases whose estimated memory exceeds this")
    ap.add_argument("--out", default=None, help="JSON file (default benchmarks/bench_riccati_<platform>_<date>_<commit>.json)")
    args = ap.parse_args()

    dev = jax.devices()[0]
    date, rev = datetime.date.today().isoformat(), commit()
    out_path = pathlib.Path(args.out or ROOT / "benchmarks" / f"bench_riccati_{dev.platform}_{date}_{rev}.json")
    rows = []
    print(f"device {dev.device_kind} ({dev.platform}), jax {jax.__version__}, ns {NS}, nv {NV}")
    print(f"{'dtype':>8s}{'N':>6s}{'batch':>7s}{'sequential ms':>15s}{'parallel ms':>13s}{'speed-up':>10s}"
          f"{'compile s (seq/par)':>21s}{'rel. diff':>11s}")
    for dtype in args.dtype:
        for n_stages in args.N:
            for batch in args.batch:
                itemsize = np.dtype(dtype).itemsize
                gib = 40 * batch * (n_stages + 1) * (NS + NV) ** 2 * itemsize / 2**30  # ~40 stage-sized arrays live
                row = {"dtype": dtype, "N": n_stages, "batch": batch, "ns": NS, "nv": NV}
                if gib > args.max_gib:
                    rows.append({**row, "skipped": f"estimated {gib:.1f} GiB > --max-gib {args.max_gib}"})
                    print(f"{dtype:>8s}{n_stages:6d}{batch:7d}   skipped (estimated {gib:.1f} GiB)", flush=True)
                    continue
                a, b = (jnp.asarray(m, dtype) for m in integrator(N_DOF, n_stages))
                prob = problems(batch, n_stages, dtype)
                seq, c_seq, t_seq = time_it(step_fn(riccati, a, b), prob, args.repeats)
                par, c_par, t_par = time_it(step_fn(riccati_parallel, a, b), prob, args.repeats)
                ref = np.concatenate([np.asarray(seq.ds, np.float64).ravel(), np.asarray(seq.dv, np.float64).ravel()])
                got = np.concatenate([np.asarray(par.ds, np.float64).ravel(), np.asarray(par.dv, np.float64).ravel()])
                diff = float(np.max(np.abs(got - ref)) / np.max(np.abs(ref)))
                row.update(sequential_ms=t_seq, parallel_ms=t_par, speedup=t_seq / t_par,
                           compile_sequential_s=c_seq, compile_parallel_s=c_par, relative_difference=diff)
                rows.append(row)
                print(f"{dtype:>8s}{n_stages:6d}{batch:7d}{t_seq:15.3f}{t_par:13.3f}{t_seq / t_par:10.2f}"
                      f"{c_seq:10.1f} /{c_par:8.1f}{diff:11.1e}", flush=True)
    result = {"benchmark": "riccati step: factorize + back_substitute, sequential vs parallel (vmap over the batch)",
              "date": date, "commit": rev, "device": dev.device_kind, "platform": dev.platform, "jax": jax.__version__,
              "repeats": args.repeats, "rows": rows}
    out_path.parent.mkdir(parents=True, exist_ok=True)
    out_path.write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {os.path.relpath(out_path, ROOT) if out_path.is_relative_to(ROOT) else out_path}")


if __name__ == "__main__":
    main()
