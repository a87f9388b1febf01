"""Benchmark of the SPH: particle x steps per second (fluid + wall particles, float32) for
the paper's cup filled to ``--fill`` at spacing ``--dx``, batched over ``--batch`` fillings
with vmap, on the default JAX device. Compile time is excluded (one warm-up call).

    python scripts/bench_sph.py [--dx 0.004] [--fill 0.04] [--batch 1,9] [--steps 200]
Prints a table and merges its rows into benchmarks/bench_sph.json (one entry per device).
Needs only jax + numpy (no MuJoCo).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))


def bench(dx: float, fill: float, batch: int, steps: int, rebuild: int = 10) -> dict:
    import jax

    from jaxwaiter.liquid import geometry, sph, validation

    par = sph.SPHParams(dx=dx, c0=12.0, alpha=0.1)
    fills = list(np.linspace(fill * 0.8, fill, batch)) if batch > 1 else [fill]
    stacked, counts = validation.stack_fillings(geometry.PAPER_CUP, fills, dx, par)
    mo = validation.pulse_motion(2.0, 0.05, 1.0)
    f = jax.jit(jax.vmap(sph.simulate, (None, 0, None, None, None)), static_argnums=(3, 4))
    nb = max(1, steps // rebuild)
    t0 = time.perf_counter()
    jax.block_until_ready(f(par, stacked, mo, nb, rebuild))
    compile_s = time.perf_counter() - t0
    reps = []
    for _ in range(2):
        t0 = time.perf_counter()
        jax.block_until_ready(f(par, stacked, mo, nb, rebuild))
        reps.append(time.perf_counter() - t0)
    wall = min(reps)
    n_part = int(stacked.x0.shape[0] * stacked.x0.shape[1])
    return {"dx": dx, "fill": fill, "batch": batch, "particles": n_part, "fluid_particles": int(sum(counts)),
                "steps": nb * rebuild, "seconds": wall, "first_call_s": compile_s,
                "particle_steps_per_s": n_part * nb * rebuild / wall, "max_neighbors": stacked.grid.max_neighbors}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--dx", type=float, default=0.004)
    p.add_argument("--fill", type=float, default=0.04)
    p.add_argument("--batch", default="1,9")
    p.add_argument("--steps", type=int, default=200)
    p.add_argument("--out", default="benchmarks/bench_sph.json")
    a = p.parse_args(argv)
    import jax

    dev = jax.devices()[0]
    name = str(getattr(dev, "device_kind", dev.platform))
    rows = [bench(a.dx, a.fill, int(b), a.steps) for b in a.batch.split(",")]
    print(f"device: {name} ({dev.platform}), jax {jax.__version__}, float32")
    print(f"{'batch':>5} {'particles':>10} {'steps':>6} {'s':>8} {'particle-steps/s':>17}")
    for r in rows:
        print(f"{r['batch']:5d} {r['particles']:10d} {r['steps']:6d} {r['seconds']:8.3f} {r['particle_steps_per_s']:17.3e}")
    data = {}
    if os.path.exists(a.out):
        with open(a.out) as fh:
            data = json.load(fh)
    data[name] = {"platform": dev.platform, "jax": jax.__version__, "rows": rows}
    os.makedirs(os.path.dirname(a.out) or ".", exist_ok=True)
    with open(a.out, "w") as fh:
        json.dump(data, fh, indent=1)
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
