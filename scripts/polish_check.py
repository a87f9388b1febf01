"""The active-set polish against the augmented Lagrangian alone, on the paper scenario.

    python scripts/polish_check.py --N 30 --mu0 0.5,0.51,0.49
    python scripts/polish_check.py --N 150 --mu0 0.5

Prints, per case, status, t_e, KKT residual, violation and solve time with the default options
and with ``polish_steps=0``.
"""

from __future__ import annotations

import argparse
import sys


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--N", type=int, default=30)
    ap.add_argument("--mu0", default="0.5")
    args = ap.parse_args(argv)
    import jaxwaiter as jw

    scen = jw.load_scenario("paper").replace(N=args.N)
    for mu in (float(x) for x in args.mu0.split(",")):
        for label, opts in (("polished", jw.SolverOptions(method="al")), ("AL only", jw.SolverOptions(method="al").with_al(polish_steps=0))):
            sol = jw.solve(jw.with_params(scen, {"mu0": mu}), options=opts)
            print(f"N {args.N} mu0 {mu} {label:<9} {jw.Status(int(sol.status)).name.lower():<11} t_e {float(sol.t_e):.8f} s  "
                  f"kkt {float(sol.kkt):.1e}  violation {float(sol.max_violation):.1e}  {int(sol.inner_iterations)} Newton steps  "
                  f"solve {sol.solve_time:.1f} s  compile {sol.compile_time:.0f} s", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
