"""First sloshing frequency in the paper's cup: 3-D SPH (lateral pulse, centre-of-mass fit)
against the mechanical model's equivalent-cylinder frequency, for several fillings.

    python scripts/slosh_frequency_check.py [--dx 0.003] [--fill 0.02,0.026,0.04,0.052]
Prints a table and writes benchmarks/slosh_frequency.json. Needs only jax, numpy, scipy.
"""

from __future__ import annotations

import argparse
import json
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))


def main(argv=None) -> int:
    import jax

    from jaxwaiter.liquid import geometry, slosh_model, validation

    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--dx", type=float, default=0.003)
    p.add_argument("--fill", default="0.02,0.026,0.04,0.052")
    p.add_argument("--out", default="benchmarks/slosh_frequency.json")
    a = p.parse_args(argv)
    rows = []
    for h in (float(v) for v in a.fill.split(",")):
        f_sph, _, _, res = validation.sloshing_frequency(geometry.PAPER_CUP, h, a.dx, t_end=0.4)
        f_m = slosh_model.natural_frequency_hz(slosh_model.cup_model(geometry.PAPER_CUP, h))
        rows.append({"fill": h, "dx": a.dx, "f_sph_hz": f_sph, "f_model_hz": f_m, "rel_diff": (f_m - f_sph) / f_sph,
                     "overflow": bool(res.records.overflow.any())})
        print(f"fill {h * 1e3:5.1f} mm  SPH {f_sph:6.3f} Hz  model {f_m:6.3f} Hz  ({(f_m - f_sph) / f_sph:+.1%})", flush=True)
    dev = jax.devices()[0]
    os.makedirs(os.path.dirname(a.out) or ".", exist_ok=True)
    with open(a.out, "w") as fh:
        json.dump({"device": str(getattr(dev, "device_kind", dev.platform)), "rows": rows}, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
