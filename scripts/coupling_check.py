"""The contact models in MuJoCo: the coupled slip condition (the default) against the paper's.

    python scripts/coupling_check.py 150 coupled,paper [--out coupling_check.json]

For each contact model: solve the paper scenario at N intervals, then replay the optimum in
C MuJoCo (verification defaults) over mu_sim = (0.85 .. 1.05) mu0 and time scalings 1 and 1.1;
prints t_e, the smallest friction each cup needs by the model (nodes and fine grid), per case
the largest slip (mm), tilt (deg), lift (mm), twist (deg) of the cups, and the verdict at
mu_sim = mu0 (1 mm, 1 deg, 1 deg); writes the figures as JSON.
"""
import argparse
import json
import time

import numpy as np

import jaxwaiter as jw
from jaxwaiter.verification.sweep import Sweep
from jaxwaiter.verification.verdict import case_verdict

ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
ap.add_argument("N", type=int)
ap.add_argument("models", help="comma-separated contact models (coupled, paper)")
ap.add_argument("--out", default="coupling_check.json")
args = ap.parse_args()
base = jw.load_scenario("paper").replace(N=args.N)
mu0 = float(base.cups.mu0[0])
factors = (0.85, 0.9, 0.95, 0.98, 1.0, 1.02, 1.05)
report = {"N": args.N, "mu0": mu0, "models": {}}
for name in args.models.split(","):
    scen = base.replace(contact_model=name)
    sol = jw.solve(scen)
    mu_min = np.asarray(sol.min_friction)
    print(f"{name}: {jw.Status(int(sol.status)).name} t_e {float(sol.t_e):.6f} s, violation {float(sol.max_violation):.1e} "
          f"(fine grid {float(sol.max_violation_fine):.1e}), min friction {np.round(mu_min, 4).tolist()}, "
          f"solve {sol.solve_time:.1f} s, compile {sol.compile_time:.0f} s", flush=True)
    t0 = time.time()
    v = jw.verify(scen, sol, sweep=Sweep(mu=tuple(mu0 * f for f in factors), scale=(1.0, 1.1)))
    cases = []
    for b in range(v.cases.n_cases):
        row = {"mu_over_mu0": float(v.cases.mu[b, 0]) / mu0, "scale": float(v.cases.scale[b]),
               **{k: np.asarray(getattr(v, k)[b]).tolist() for k in ("slip_mm", "tilt_deg", "lift_mm", "twist_deg", "fallen")},
               "verdict": case_verdict(v, b).word}
        cases.append(row)
        print(f"   mu {row['mu_over_mu0']:.2f} mu0 scale {row['scale']:.1f}: slip {np.max(v.slip_mm[b]):8.3f} mm "
              f"tilt {np.max(v.tilt_deg[b]):.3f} lift {np.max(v.lift_mm[b]):.3f} twist {np.max(v.twist_deg[b]):.3f}  {row['verdict']}",
              flush=True)
    nominal = int(np.where(np.isclose(v.cases.mu[:, 0], mu0) & np.isclose(v.cases.scale, 1.0))[0][0])
    print(f"   at mu0: {case_verdict(v, nominal).text}; verify {time.time() - t0:.0f} s", flush=True)
    report["models"][name] = {"t_e": float(sol.t_e), "status": jw.Status(int(sol.status)).name, "min_friction": mu_min.tolist(),
                              "max_violation_fine": float(sol.max_violation_fine), "cases": cases,
                              "verdict_at_mu0": case_verdict(v, nominal).text}
with open(args.out, "w") as fh:
    json.dump(report, fh, indent=1)
print(f"wrote {args.out}")
