"""Time the pieces of one SPH step (paper cup, float32, default device): a neighbour-list
build, the force evaluation (``sph.rates``), and a whole step of ``sph.simulate`` (its time
for many steps over their number), for ``--batch`` fillings stacked.

    python scripts/profile_sph.py [--dx 0.003] [--fill 0.04] [--batch 1,9] [--out FILE.json]
Prints a table of milliseconds per call (median of ``--reps``).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))


def _median_ms(f, *args, reps=20):
    import jax

    jax.block_until_ready(f(*args))
    ts = []
    for _ in range(reps):
        t0 = time.perf_counter()
        jax.block_until_ready(f(*args))
        ts.append(time.perf_counter() - t0)
    return 1e3 * float(np.median(ts))


def profile(dx: float, fill: float, batch: int, reps: int, steps: int = 200) -> dict:
    import jax
    import jax.numpy as jnp

    from jaxwaiter.liquid import geometry, motion, sph, validation

    par = sph.SPHParams(dx=dx, c0=12.0, alpha=0.1)
    fills = list(np.linspace(fill * 0.8, fill, batch)) if batch > 1 else [fill]
    sy, _ = validation.stack_fillings(geometry.PAPER_CUP, fills, dx, par)
    par32 = jax.tree_util.tree_map(lambda a: jnp.asarray(a, jnp.float32), par)
    mo = validation.pulse_motion(2.0, 0.05, 1.0)
    fs = motion.sample(mo, jnp.float32(0.01))
    st_full = jax.vmap(sph.initial_state)(sy)
    st = jax.vmap(sph._fluid_part)(sy, st_full)
    build = jax.jit(jax.vmap(lambda s, x, a: sph.build_lists(par32, s, x, a)))
    lists = build(sy, st_full.x, st_full.active)
    rates = jax.jit(jax.vmap(lambda s, t, li: sph.rates(par32, s, t, li, fs, mo.gravity)))
    sim = jax.jit(sph.simulate, static_argnums=(3, 4))
    n = max(10, steps // 10 * 10)
    row = {"batch": batch, "particles": int(sy.x0.shape[0] * sy.x0.shape[1]),
           "build_ms": _median_ms(build, sy, st_full.x, st_full.active, reps=reps),
           "rates_ms": _median_ms(rates, sy, st, lists, reps=reps),
           "step_ms": _median_ms(sim, par, sy, mo, n // 10, 10, reps=max(3, reps // 4)) / n}
    return row


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--dx", type=float, default=0.003)
    p.add_argument("--fill", type=float, default=0.04)
    p.add_argument("--batch", default="1,9")
    p.add_argument("--reps", type=int, default=20)
    p.add_argument("--steps", type=int, default=200, help="steps of the whole-step timing")
    p.add_argument("--out", default=None)
    a = p.parse_args(argv)
    import jax

    rows = [profile(a.dx, a.fill, int(b), a.reps, a.steps) for b in a.batch.split(",")]
    dev = jax.devices()[0]
    print(f"device: {getattr(dev, 'device_kind', dev.platform)}, jax {jax.__version__}")
    print(f"{'batch':>5} {'particles':>10} {'build ms':>9} {'rates ms':>9} {'step ms':>8}")
    for r in rows:
        print(f"{r['batch']:5d} {r['particles']:10d} {r['build_ms']:9.3f} {r['rates_ms']:9.3f} {r['step_ms']:8.4f}")
    if a.out:
        with open(a.out, "w") as fh:
            json.dump(rows, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
