"""Benchmark of the SPH: particle x steps per second (fluid + wall particles, float32) for
the paper's cup filled to ``--fill`` at spacing ``--dx``, ``--batch`` fillings run as one
stacked batch, on the default JAX device. Compile time is excluded (one warm-up call); the
time is the best of ``--reps`` calls.

    python scripts/bench_sph.py [--dx 0.003] [--fill 0.04] [--batch 1,9] [--steps 200]
                                [--rebuild adaptive,10] [--out benchmarks/bench_sph.json]

``--rebuild``: ``adaptive`` (lists rebuilt when a particle moved half the skin, the default
of ``sph.simulate``) and/or a fixed interval n (rebuilt every n steps, to show the cost of a
rebuild). Every row carries the run's own checks: ``skin_ok``, ``overflow`` and the number of
list builds. Prints a table and merges its rows into ``--out`` under the device name, with
the date and the git commit. Needs only jax + numpy (no MuJoCo).
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import subprocess
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))


def bench(dx: float, fill: float, batch: int, steps: int, rebuild: int | None, record_every: int = 10,
          reps: int = 3, wet: float | None = None) -> dict:
    import jax

    from jaxwaiter.liquid import geometry, sph, validation

    par = sph.SPHParams(dx=dx, c0=12.0, alpha=0.1)
    fills = list(np.linspace(fill * 0.8, fill, batch)) if batch > 1 else [fill]
    stacked, counts = validation.stack_fillings(geometry.PAPER_CUP, fills, dx, par, wet_wall_fraction=wet)
    mo = validation.pulse_motion(2.0, 0.05, 1.0)
    f = jax.jit(sph.simulate, static_argnums=(3, 4, 5))
    nb = max(1, steps // record_every)
    t0 = time.perf_counter()
    res = jax.block_until_ready(f(par, stacked, mo, nb, record_every, rebuild))
    compile_s = time.perf_counter() - t0
    times = []
    for _ in range(reps):
        t0 = time.perf_counter()
        jax.block_until_ready(f(par, stacked, mo, nb, record_every, rebuild))
        times.append(time.perf_counter() - t0)
    wall = min(times)
    n_part = int(stacked.x0.shape[0] * stacked.x0.shape[1])
    return {"dx": dx, "fill": fill, "batch": batch, "particles": n_part, "fluid_particles": int(sum(counts)),
            "steps": nb * record_every, "rebuild": "adaptive" if rebuild is None else rebuild,
            "seconds": wall, "seconds_all": times, "first_call_s": compile_s,
            "particle_steps_per_s": n_part * nb * record_every / wall,
            "n_rebuilds": int(np.asarray(res.n_rebuilds).ravel()[0]),
            "skin_ok": bool(np.all(np.asarray(res.skin_ok))),
            "overflow": bool(np.any(np.asarray(res.records.overflow))),
            "max_neighbors": stacked.grid.max_neighbors, "max_wall_neighbors": stacked.grid.max_wall_neighbors,
            "max_wet_walls": stacked.grid.max_wet_walls}


def _commit() -> str:
    try:
        here = os.path.dirname(os.path.abspath(__file__))
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=here, capture_output=True, text=True,
                              check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--dx", type=float, default=0.003)
    p.add_argument("--fill", type=float, default=0.04)
    p.add_argument("--batch", default="1,9")
    p.add_argument("--steps", type=int, default=200)
    p.add_argument("--rebuild", default="adaptive", help="comma list of 'adaptive' and/or fixed intervals")
    p.add_argument("--reps", type=int, default=3)
    p.add_argument("--wet-walls", type=float, default=None, help="wall fraction given a wall pressure (default all)")
    p.add_argument("--commit", default=None, help="commit to record (default: git rev-parse HEAD)")
    p.add_argument("--out", default="benchmarks/bench_sph.json")
    a = p.parse_args(argv)
    import jax

    dev = jax.devices()[0]
    name = str(getattr(dev, "device_kind", dev.platform))
    modes = [None if m == "adaptive" else int(m) for m in a.rebuild.split(",")]
    rows = [bench(a.dx, a.fill, int(b), a.steps, m, reps=a.reps, wet=a.wet_walls) for m in modes for b in a.batch.split(",")]
    print(f"device: {name} ({dev.platform}), jax {jax.__version__}, float32")
    print(f"{'batch':>5} {'particles':>10} {'steps':>6} {'rebuild':>8} {'builds':>6} {'s':>8} {'particle-steps/s':>17}"
          f" {'skin_ok':>7} {'overflow':>8}")
    for r in rows:
        print(f"{r['batch']:5d} {r['particles']:10d} {r['steps']:6d} {str(r['rebuild']):>8} {r['n_rebuilds']:6d}"
              f" {r['seconds']:8.4f} {r['particle_steps_per_s']:17.3e} {str(r['skin_ok']):>7} {str(r['overflow']):>8}")
    data = {}
    if os.path.exists(a.out):
        with open(a.out) as fh:
            data = json.load(fh)
    data[name] = {"platform": dev.platform, "jax": jax.__version__, "date": datetime.date.today().isoformat(),
                  "commit": a.commit or _commit(), "rows": rows}
    os.makedirs(os.path.dirname(a.out) or ".", exist_ok=True)
    with open(a.out, "w") as fh:
        json.dump(data, fh, indent=1)
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
