"""SPH study of the filled cup along solved trajectories (paper Section 6): critical filling
height h_crit, spill time and landing points, with and without a superposed tray vibration.

Input: cup-frame motions as .npz files (written by ``jaxwaiter slosh --export-motion`` or
``jaxwaiter.liquid.trajectory.cup_frame_motion``), so this script needs only jax + numpy
(no MuJoCo) and runs on a bare GPU machine. All fillings of one motion run in one vmap.

    python scripts/liquid_study.py --motion rigid=path.npz [--motion aware=path2.npz]
        --fill 0.020:0.060:9 [--vibration 5,2] [--dx 0.004] [--out DIR]
Prints a table; writes DIR/liquid_study.json.
"""

from __future__ import annotations

import argparse
import json
import os
import sys

import numpy as np  # noqa: F401

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
from jaxwaiter.liquid.study import h_crit, parse_fill, run_case


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--motion", action="append", required=True, help="NAME=FILE.npz (repeatable)")
    p.add_argument("--fill", default="0.020:0.060:9")
    p.add_argument("--dx", type=float, default=0.004)
    p.add_argument("--vibration", default=None, help="F,A: add A m/s^2 at F Hz on all axes (also runs without)")
    p.add_argument("--t-after", type=float, default=0.3)
    p.add_argument("--out", default="benchmarks")
    a = p.parse_args(argv)
    fills = parse_fill(a.fill)
    vib = tuple(float(v) for v in a.vibration.split(",")) if a.vibration else None
    cases = {}
    for spec in a.motion:
        name, path = spec.split("=", 1)
        cases[name] = run_case(path, fills, a.dx, None, a.t_after)
        if vib and name.startswith("rigid"):
            cases[name + "+vibration"] = run_case(path, fills, a.dx, vib, a.t_after)
    import jax

    dev = jax.devices()[0]
    result = {"device": str(getattr(dev, "device_kind", dev.platform)), "platform": dev.platform, "cases": cases}
    for name, c in cases.items():
        if not c["sound"]:
            # a run that missed neighbours or overflowed its lists gives no result
            c["h_crit_bracket"] = None
            print(f"\n{name}: NOT SOUND (skin_ok {c['skin_ok']}, list overflow in some filling): no h_crit reported")
            continue
        lo, hi = h_crit(c)
        c["h_crit_bracket"] = [lo, hi]
        print(f"\n{name}: t_e {c['t_e']:.3f} s, dx {c['dx'] * 1e3:.1f} mm, {c['steps']} steps, "
              f"{c['n_rebuilds']} list builds, {c['wall_s_incl_compile']:.1f} s, h_crit in ({lo}, {hi}]")
        print(f"  {'fill mm':>8} {'spilled':>8} {'t_spill s':>10} {'z_wall max mm':>14}")
        for f in c["fills"]:
            ts = f"{f['first_spill_time']:.3f}" if f["first_spill_time"] is not None else "-"
            print(f"  {f['fill'] * 1e3:8.1f} {f['n_spilled']:8d} {ts:>10} {f['z_wall_max'] * 1e3:14.1f}")
    os.makedirs(a.out, exist_ok=True)
    with open(os.path.join(a.out, "liquid_study.json"), "w") as fh:
        json.dump(result, fh, indent=1)
    print(f"\ndevice {result['device']}; wrote {os.path.join(a.out, 'liquid_study.json')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
