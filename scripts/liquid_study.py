"""SPH study of the filled cup along solved trajectories (paper Section 6): critical filling
height h_crit, spill time and spilled particles per filling, with and without a superposed
tray vibration, and a finer spacing for chosen (motion, filling) pairs (convergence check).

Input: cup-frame motions as .npz files (written by ``jaxwaiter slosh`` as cup_motion.npz, or
``jaxwaiter.liquid.study.save_motion`` with ``jaxwaiter.liquid.trajectory.cup_frame_motion``),
so this script needs only jax + numpy (no MuJoCo, no SciPy) and runs on a bare GPU machine.
All fillings of one motion run as one batch.

    python scripts/liquid_study.py --motion rigid=path.npz [--motion aware50=path2.npz ...]
        [--fill 0.020:0.060:9] [--dx 0.003] [--vibration 5,2]
        [--fine-dx 0.002 --fine aware50=0.050 ...] [--budget-s 480] [--out DIR]

Cases run in this order: every motion at --dx without, then with the vibration (on every
motion), then each --fine pair at --fine-dx. Before running, the runtime of every case is
estimated from --rate (particle-steps per second) and printed; a case whose estimate (by the
rate measured so far, once there is one) would end after --budget-s is not run and listed as
skipped. A batch whose neighbour lists overflowed is run again with larger lists
(``study.run_case``). Writes DIR/liquid_study.json and DIR/liquid_study.md after every case.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
from jaxwaiter.liquid.study import case_size, h_crit, parse_fill, run_case

RATE_H200 = 1.54e8
"""Particle-steps per second of the SPH on one NVIDIA H200 at dx = 3 mm, batch 9, one list
build per 200 steps, compile excluded (docs/benchmarks.md, bench_sph_h200_2026-12-17.json)."""

RATE_STUDY_H200 = 8.3e7
"""The same card's rate over a whole study case (compile and about one list build per 13
steps included; liquid_study_h200_2026-12-17.json): the estimate the budget check uses."""


def _pair(spec: str, what: str):
    if "=" not in spec:
        raise SystemExit(f"{what} = {spec!r} is invalid: NAME=VALUE")
    return spec.split("=", 1)


def plan(a) -> list[dict]:
    """The cases to run, in order: (name, motion file, fills, dx, vibration)."""
    motions = dict(_pair(s, "--motion") for s in a.motion)
    for name, path in motions.items():
        if not os.path.isfile(path):
            raise SystemExit(f"--motion {name}={path}: no such file")
    fills = parse_fill(a.fill)
    vib = tuple(float(v) for v in a.vibration.split(",")) if a.vibration else None
    cases = [{"name": n, "motion": p, "fills": fills, "dx": a.dx, "vibration": None} for n, p in motions.items()]
    if vib:
        cases += [{"name": f"{n}+vibration", "motion": p, "fills": fills, "dx": a.dx, "vibration": vib}
                  for n, p in motions.items()]
    for spec in a.fine or []:
        n, h = _pair(spec, "--fine")
        if n not in motions:
            raise SystemExit(f"--fine {spec}: motion {n!r} is not among --motion ({', '.join(motions)})")
        cases.append({"name": f"{n}@dx{a.fine_dx * 1e3:g}mm", "motion": motions[n], "fills": [float(h)],
                      "dx": a.fine_dx, "vibration": None, "fine_of": n})
    for c in cases:
        c["particles"], c["steps"] = case_size(c["motion"], c["fills"], c["dx"], a.t_after)
        c["particle_steps"] = c["particles"] * c["steps"]
    return cases


def _fmt(v, scale=1.0, nd=1):
    return "-" if v is None else f"{v * scale:.{nd}f}"


def markdown(result: dict) -> str:
    """The study's tables: one row per case, one per filling, and the convergence pairs."""
    lines = [f"# SPH study ({result['device']})", "",
             "| case | dx mm | vibration | sound | h_crit (mm) | fillings sound | list builds | attempts (capacity) | s |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for name, c in result["cases"].items():
        if "skipped" in c:
            lines.append(f"| {name} | {c['dx'] * 1e3:g} | {c['vibration'] or '-'} | not run: {c['skipped']} | - | - | - | - | - |")
            continue
        lo, hi = c["h_crit_bracket"]
        hc = f"({_fmt(lo, 1e3)}, {_fmt(hi, 1e3)}]"
        ns = sum(f["sound"] for f in c["fills"])
        att = ", ".join(f"{x['capacity']:.2f}" for x in c["attempts"])
        lines.append(f"| {name} | {c['dx'] * 1e3:g} | {c['vibration'] or '-'} | {'yes' if c['sound'] else 'no'} | {hc} "
                     f"| {ns}/{len(c['fills'])} | {c['n_rebuilds']} | {len(c['attempts'])} ({att}) "
                     f"| {c['wall_s_incl_compile']:.1f} |")
    lines += ["", "Per filling (spilled: particles over the rim; lost: left the grid's box another way, "
              "e.g. through the wall; sound: lists never overflowed, skin held, nothing lost):", "",
              "| case | fill mm | fluid particles | spilled | first spill s | lost | highest wall surface mm | sound |",
              "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for name, c in result["cases"].items():
        for f in c.get("fills", []):
            lines.append(f"| {name} | {f['fill'] * 1e3:.1f} | {f['n_fluid']} | {f['n_spilled']} "
                         f"| {_fmt(f['first_spill_time'], 1, 3)} | {f['n_lost']} | {f['z_wall_max'] * 1e3:.1f} "
                         f"| {'yes' if f['sound'] else 'no'} |")
    conv = [(n, c) for n, c in result["cases"].items() if c.get("fine_of") and "fills" in c]
    if conv:
        lines += ["", "Convergence (the same motion and filling at two spacings):", "",
                  "| motion | fill mm | dx mm | spilled (fraction) | first spill s | highest wall surface mm | sound |",
                  "| --- | --- | --- | --- | --- | --- | --- |"]
        for n, c in conv:
            coarse = result["cases"].get(c["fine_of"], {})
            for cc in (coarse, c):
                for f in cc.get("fills", []):
                    if abs(f["fill"] - c["fills"][0]["fill"]) < 1e-9:
                        lines.append(f"| {c['fine_of']} | {f['fill'] * 1e3:.1f} | {cc['dx'] * 1e3:g} "
                                     f"| {f['n_spilled']} ({f['spilled_mass_fraction']:.4f}) "
                                     f"| {_fmt(f['first_spill_time'], 1, 3)} | {f['z_wall_max'] * 1e3:.1f} "
                                     f"| {'yes' if f['sound'] else 'no'} |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--motion", action="append", required=True, help="NAME=FILE.npz (repeatable)")
    p.add_argument("--fill", default="0.020:0.060:9", help="fillings (m): a:b:n or a,b,c")
    p.add_argument("--dx", type=float, default=0.003, help="particle spacing (m)")
    p.add_argument("--vibration", default=None, help="F,A: also run every motion with A m/s^2 at F Hz on all axes")
    p.add_argument("--fine", action="append", help="NAME=FILL: also run motion NAME at --fine-dx for this filling (m)")
    p.add_argument("--fine-dx", type=float, default=0.002, help="spacing of the --fine runs (m)")
    p.add_argument("--t-after", type=float, default=0.3, help="time simulated after t_e (s)")
    p.add_argument("--rate", type=float, default=RATE_STUDY_H200,
                   help="particle-steps/s for the runtime estimate before the first case")
    p.add_argument("--budget-s", type=float, default=480.0, help="wall time (s) after which no case is started")
    p.add_argument("--max-attempts", type=int, default=3, help="runs per case when its lists overflow")
    p.add_argument("--out", default="benchmarks", help="output folder")
    a = p.parse_args(argv)
    t_start = time.perf_counter()
    cases = plan(a)
    total = sum(c["particle_steps"] for c in cases)
    print(f"{len(cases)} cases, {total:.3e} particle-steps; estimated {total / RATE_H200:.0f} s at "
          f"{RATE_H200:.3g} particle-steps/s (benchmark, compile excluded), {total / a.rate:.0f} s at "
          f"{a.rate:.3g} (whole study cases, compile included); budget {a.budget_s:.0f} s", flush=True)
    for c in cases:
        print(f"  {c['name']:24s} dx {c['dx'] * 1e3:g} mm, {len(c['fills'])} fillings, {c['particles']} particles, "
              f"{c['steps']} steps: ~{c['particle_steps'] / a.rate:.0f} s", flush=True)
    import jax

    dev = jax.devices()[0]
    result = {"device": str(getattr(dev, "device_kind", dev.platform)), "platform": dev.platform,
              "jax": jax.__version__, "argv": sys.argv[1:] if argv is None else list(argv),
              "estimate_s": total / a.rate, "cases": {}}
    os.makedirs(a.out, exist_ok=True)
    done_ps, done_s = 0.0, 0.0
    for c in cases:
        rate = done_ps / done_s if done_s > 0 else a.rate
        elapsed = time.perf_counter() - t_start
        est = c["particle_steps"] / rate
        meta = {k: c[k] for k in ("dx", "vibration", "particles", "steps") if k in c}
        if "fine_of" in c:
            meta["fine_of"] = c["fine_of"]
        if elapsed + est > a.budget_s:
            result["cases"][c["name"]] = dict(meta, skipped=f"time budget (estimated {est:.0f} s, {elapsed:.0f} s used)")
            print(f"\n{c['name']}: skipped, estimated {est:.0f} s after {elapsed:.0f} s (budget {a.budget_s:.0f} s)")
            continue
        r = run_case(c["motion"], c["fills"], c["dx"], c["vibration"], a.t_after, max_attempts=a.max_attempts,
                     deadline=t_start + a.budget_s)
        r.update({k: v for k, v in meta.items() if k == "fine_of"})
        done_ps += r["particles_total"] * r["steps"] * len(r["attempts"])
        done_s += r["wall_s_incl_compile"]
        lo, hi = h_crit(r)
        r["h_crit_bracket"] = [lo, hi]
        result["cases"][c["name"]] = r
        print(f"\n{c['name']}: t_e {r['t_e']:.3f} s, dx {r['dx'] * 1e3:g} mm, {r['steps']} steps, {r['n_rebuilds']} list "
              f"builds, {len(r['attempts'])} attempt(s), {r['wall_s_incl_compile']:.1f} s (estimated {est:.0f} s), "
              f"sound {r['sound']}, h_crit in ({lo}, {hi}] over the sound fillings", flush=True)
        print(f"  {'fill mm':>8} {'spilled':>8} {'t_spill s':>10} {'lost':>5} {'z_wall max mm':>14} {'sound':>6}")
        for f in r["fills"]:
            ts = f"{f['first_spill_time']:.3f}" if f["first_spill_time"] is not None else "-"
            print(f"  {f['fill'] * 1e3:8.1f} {f['n_spilled']:8d} {ts:>10} {f['n_lost']:5d} "
                  f"{f['z_wall_max'] * 1e3:14.1f} {str(f['sound']):>6}", flush=True)
        result["wall_s"] = time.perf_counter() - t_start
        with open(os.path.join(a.out, "liquid_study.json"), "w") as fh:
            json.dump(result, fh, indent=1)
        with open(os.path.join(a.out, "liquid_study.md"), "w") as fh:
            fh.write(markdown(result))
    result["wall_s"] = time.perf_counter() - t_start
    with open(os.path.join(a.out, "liquid_study.json"), "w") as fh:
        json.dump(result, fh, indent=1)
    with open(os.path.join(a.out, "liquid_study.md"), "w") as fh:
        fh.write(markdown(result))
    print(f"\ndevice {result['device']}; {result['wall_s']:.0f} s; wrote {os.path.join(a.out, 'liquid_study.json')} "
          f"and liquid_study.md")
    return 0


if __name__ == "__main__":
    sys.exit(main())
