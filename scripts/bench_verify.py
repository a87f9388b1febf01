"""Benchmark: batched physics verification, MJX on the GPU next to C MuJoCo's multi-threaded
rollout on the CPU, same scene, same run. Prints a table and writes JSON.

    python scripts/bench_verify.py [--solution DIR/solution.json] [--batches 1024 4096 16384]
                                   [--steps 400] [--cpu-batch 1024] [--out benchmarks/bench_verify.json]

Every case replays the same trajectory (the paper optimum) with its own simulated friction
(mu from 0.3 to 0.7 across the batch: a friction sweep). Env-steps/s = cases * steps / wall
time of a compiled run (the first run compiles and is not timed). MJX runs in float32 (x64
switched off after the float64 controls are computed); C MuJoCo in float64.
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


def _card() -> str:
    try:
        out = subprocess.run(["nvidia-smi", "--query-gpu=name", "--format=csv,noheader"], capture_output=True, text=True, timeout=30, check=False)
        return out.stdout.strip() or "no GPU"
    except (OSError, subprocess.SubprocessError):
        return "no GPU"


def _load(solution: str, scenario: str):
    """(scenario, trajectory) from a solution.json; the scenario by name (robust to moved files)."""
    import jax.numpy as jnp

    from jaxwaiter.scenario.scenario import load_scenario
    from jaxwaiter.verification.replay import Trajectory

    with open(solution) as fh:
        d = json.load(fh)
    scen = load_scenario(scenario, check_static=False).replace(N=int(d["N"]))
    f = lambda k: jnp.asarray(np.asarray(d[k], dtype=float))
    return scen, Trajectory(f("time"), f("q"), f("qd"), f("qdd"), f("u"))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--solution", default="solution.json")
    ap.add_argument("--scenario", default="paper")
    ap.add_argument("--batches", type=int, nargs="+", default=[1024, 4096, 16384])
    ap.add_argument("--steps", type=int, default=400, help="simulation steps per rollout (1 ms each)")
    ap.add_argument("--cpu-batch", type=int, default=1024)
    ap.add_argument("--skip-mjx", action="store_true")
    ap.add_argument("--out", default=os.path.join("benchmarks", "bench_verify.json"))
    args = ap.parse_args()

    import jax

    import jaxwaiter  # noqa: F401  (x64 on)
    from jaxwaiter.verification import cpu, replay
    from jaxwaiter.verification.scene import build_scene
    from jaxwaiter.verification.sweep import Sweep, sweep_cases

    scen, traj = _load(args.solution, args.scenario)
    scene = build_scene(scen)
    settle = 0.2
    T = args.steps
    nominal = sweep_cases(scen, None)
    ctrl = replay.xfrc_controls(scene, replay.case_controls(scene, scen, traj, nominal, 0, T, settle))  # [T, nbody*6]
    rows = []

    def cases_for(B):
        c = sweep_cases(scen, Sweep(mu=tuple(np.linspace(0.3, 0.7, B))))
        return c, replay.case_model_fields(scene, scen, c), replay.initial_qpos(scene, scen, c)

    # C MuJoCo, multi-threaded rollout
    B = args.cpu_batch
    _, fields, q0 = cases_for(B)
    nthread = os.cpu_count() or 1
    ctrl_b = np.broadcast_to(ctrl, (B,) + ctrl.shape)
    cpu.rollout(scene.model, {k: v[:nthread] for k, v in fields.items()}, q0[:nthread], ctrl_b[:nthread, :20], nthread=nthread)
    t0 = time.perf_counter()
    _qpos, _ = cpu.rollout(scene.model, fields, q0, ctrl_b, nthread=nthread)
    wall = time.perf_counter() - t0
    rows.append({"backend": f"C MuJoCo rollout, {nthread} threads", "device": platform.processor() or platform.machine(),
                 "precision": "float64", "batch": B, "steps": T, "wall_s": wall, "env_steps_per_s": B * T / wall})
    print(f"cpu  B={B:6d}  {wall:8.3f} s  {B * T / wall:12.0f} env-steps/s", flush=True)

    card = _card()

    def dump():
        os.makedirs(os.path.dirname(args.out) or ".", exist_ok=True)
        with open(args.out, "w") as fh:
            json.dump({"card": card, "scene": f"{scen.name}: {scen.n_cups} cups, {scene.model.nbody} bodies, 16 footprint spheres per cup",
                       "python": sys.version.split()[0], "jax": jax.__version__, "rows": rows}, fh, indent=2)

    dump()
    if not args.skip_mjx:
        from jaxwaiter.verification import mjx as mjx_backend

        jax.config.update("jax_enable_x64", False)
        for B in args.batches:
            _c, fields, q0 = cases_for(B)
            t0 = time.perf_counter()
            mjx_backend.rollout(scene.model, fields, q0, ctrl, record_every=T)
            first = time.perf_counter() - t0
            t0 = time.perf_counter()
            out = mjx_backend.rollout(scene.model, fields, q0, ctrl, record_every=T)
            wall = time.perf_counter() - t0
            ok = bool(np.all(np.isfinite(out)))
            rows.append({"backend": "MJX jit+vmap", "device": f"{jax.devices()[0].platform}: {card}", "precision": "float32",
                         "batch": B, "steps": T, "wall_s": wall, "first_call_s": first, "finite": ok,
                         "env_steps_per_s": B * T / wall})
            print(f"mjx  B={B:6d}  {wall:8.3f} s  {B * T / wall:12.0f} env-steps/s  (first call {first:.1f} s, finite {ok})", flush=True)
            dump()

    cpu_rate = rows[0]["env_steps_per_s"]
    print(f"\n{'backend':<34}{'device':<34}{'batch':>7}{'env-steps/s':>14}{'vs CPU':>9}")
    for r in rows:
        print(f"{r['backend']:<34}{r['device'][:33]:<34}{r['batch']:>7}{r['env_steps_per_s']:>14.0f}{r['env_steps_per_s'] / cpu_rate:>9.2f}")
    dump()
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
