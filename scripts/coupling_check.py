"""The coupled slip condition against the paper's, checked in MuJoCo.

    python scripts/coupling_check.py 30 1.0,0.0      # N, coupling values

For each coupling c: solve the paper scenario at N intervals with slip_twist_coupling = c, then
replay the optimum in C MuJoCo over mu_sim = (0.85 .. 1.05) mu0 and time scalings 1 and 1.1;
prints t_e and per case the largest slip (mm), tilt (deg), lift (mm), twist (deg).
"""
import sys, time
import numpy as np
import jax.numpy as jnp
import jaxwaiter as jw
from jaxwaiter.verification.sweep import Sweep
N = int(sys.argv[1])
base = jw.load_scenario("paper").replace(N=N)
mu0 = float(base.cups.mu0[0])
factors = (0.85, 0.9, 0.95, 0.98, 1.0, 1.02, 1.05)
for c in [float(x) for x in sys.argv[2].split(",")]:
    scen = base.replace(slip_twist_coupling=jnp.asarray(c))
    sol = jw.solve(scen)
    print(f"c {c}: {jw.Status(int(sol.status)).name} t_e {float(sol.t_e):.6f} viol {float(sol.max_violation):.1e} fine {float(sol.max_violation_fine):.1e} solve {sol.solve_time:.1f} compile {sol.compile_time:.0f}", flush=True)
    t0 = time.time()
    v = jw.verify(scen, sol, sweep=Sweep(mu=tuple(mu0 * f for f in factors), scale=(1.0, 1.1)))
    for b in range(v.cases.n_cases):
        print(f"   mu {float(v.cases.mu[b,0])/mu0:.2f} mu0 scale {float(v.cases.scale[b]):.1f}: slip {np.max(v.slip_mm[b]):8.3f} mm tilt {np.max(v.tilt_deg[b]):.3f} lift {np.max(v.lift_mm[b]):.3f} twist {np.max(v.twist_deg[b]):.3f}", flush=True)
    print(f"   verify {time.time()-t0:.0f} s; wrench rms {np.asarray(v.force_rms)} {np.asarray(v.moment_rms)}", flush=True)
