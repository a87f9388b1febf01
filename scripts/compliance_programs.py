"""Size and compile time of the compliance-aware solve's interior-point iteration program.

For the flexible-joint problem of a scenario (``solver.compliant.compliant_problem``) the
iteration program (``ip.ip_iterations`` on the compliant stage step) is lowered for each
curvature model of the Newton step and, with ``--compile``, compiled by XLA:CPU with the
solver's compiler options, under a resident-memory guard:

- ``exact``: the exact Hessian, the stage step's costate-weighted curvature included (from its
  structure, ``compliance.step_curvature``), the link-side node rows' curvature from their
  structure (``compliance.node_derivatives``);
- ``exact_step_autodiff``: ``exact`` with the stage step's curvature by forward-over-reverse
  autodiff of the whole step (``Nonlinear.step_curvature = None``);
- ``exact_autodiff``: the same with the link-side node rows' curvature by forward-over-reverse
  autodiff of ``compliance.node_rows`` (``Nonlinear.node_derivatives = None``);
- ``exact_no_step_hessian``: ``exact`` with the stage step's costate-weighted Hessian replaced
  by zeros while tracing (``solver.dynamics.curvature``; a measurement, not a solver option):
  what the link-side rows' curvature costs on its own;
- ``gn_dynamics``: ``InteriorPointOptions.dynamics_curvature = False`` (Gauss-Newton on the
  dynamics, the constraints' curvature exact);
- ``gauss_newton``: ``SolverOptions.hessian = 'gauss_newton'`` (no curvature of any row).

    python scripts/compliance_programs.py [--N 4 8 30] [--variants exact gn_dynamics] [--compile] [--pieces [NAME ...]] [--mem-gb 10] [--out FILE]

``--pieces`` also lowers (and compiles) the link-side node rows' value, Jacobian and
dual-weighted Hessian alone at the N + 1 nodes, structured (``node_rows_structured``) and by
autodiff (``node_rows_autodiff``), and the stage step's costate-weighted Hessian alone at the N
intervals, structured (``step_curvature_structured``) and by autodiff
(``step_curvature_autodiff``), before the iteration programs.

The carry's shapes come from ``jax.eval_shape`` of the start program (nothing is solved).
A compile whose process grows past ``--mem-gb`` of resident memory is stopped and reported as
such (the whole script ends: XLA's compile cannot be interrupted otherwise).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import platform
import subprocess
import sys
import threading
import time

VARIANTS = ("exact", "exact_step_autodiff", "exact_autodiff", "exact_no_step_hessian", "gn_dynamics", "gauss_newton")
PIECES = ("node_rows_structured", "node_rows_autodiff", "step_curvature_structured", "step_curvature_autodiff")


def _rss_gb() -> float:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 2**20
    return 0.0


def _guard(limit_gb: float, peak: dict, label: dict) -> None:
    """Stop the process once its resident memory passes ``limit_gb`` (checked every 0.5 s)."""
    while True:
        rss = _rss_gb()
        peak["gb"] = max(peak["gb"], rss)
        if rss > limit_gb:
            print(f"STOPPED: {label['now']} reached {rss:.1f} GB resident (guard {limit_gb} GB)", flush=True)
            os._exit(3)
        time.sleep(0.5)


@contextlib.contextmanager
def _no_step_hessian(on: bool):
    """While tracing: ``solver.dynamics.curvature`` returns zeros (``on``), else unchanged."""
    from jaxwaiter.solver import dynamics

    keep = dynamics.curvature
    if on:
        import jax.numpy as jnp

        def zeros(dyn, s, v, costate_next):
            k = s.shape[1] + v.shape[1]
            return jnp.zeros((v.shape[0], k, k), s.dtype)

        dynamics.curvature = zeros
    try:
        yield
    finally:
        dynamics.curvature = keep


def _measure(lowered, row: dict, t_lower: float, compile_: bool, peak: dict) -> dict:
    """``row`` with the lowered program's StableHLO size and, with ``compile_``, its compile
    time and the peak resident memory; printed as a JSON line."""
    row = {**row, "stablehlo_kB": round(len(lowered.as_text()) / 1e3, 1), "trace_lower_s": round(t_lower, 1)}
    if compile_:
        print(json.dumps(row), "compiling ...", flush=True)
        peak["gb"] = _rss_gb()
        t0 = time.perf_counter()
        lowered.compile()
        row["compile_s"] = round(time.perf_counter() - t0, 1)
        row["peak_rss_GB"] = round(peak["gb"], 2)
    print(json.dumps(row), flush=True)
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--N", type=int, nargs="+", default=[4, 8])
    ap.add_argument("--scenario", default="paper_compliant")
    ap.add_argument("--variants", nargs="*", default=list(VARIANTS), choices=VARIANTS)
    ap.add_argument("--compile", action="store_true", help="also compile each program (XLA:CPU) and time it")
    ap.add_argument("--pieces", nargs="*", choices=PIECES, default=None,
                    help="also the link-side node rows' derivatives alone (no names: both)")
    ap.add_argument("--mem-gb", type=float, default=10.0, help="resident-memory guard of the compiles (GB)")
    ap.add_argument("--t-e", type=float, default=2.97, help="start's final time (s) that chooses the RK4 substeps")
    ap.add_argument("--out", default=None, help="JSON file for the rows")
    args = ap.parse_args()

    import jax

    jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp
    import numpy as np

    from jaxwaiter._xla import jit as xla_jit
    from jaxwaiter.scenario.scenario import load_scenario
    from jaxwaiter.solver.compliant import compliant_problem
    from jaxwaiter._pytree import replace
    from jaxwaiter.dynamics import compliance as C
    from jaxwaiter.solver.ip import stage_constraints
    from jaxwaiter.solver.row_derivatives import value_jacobian_hessian
    from jaxwaiter.solver import dynamics
    from jaxwaiter.solver.options import SolverOptions
    from jaxwaiter.solver.staged import _start_program, _steps_program
    from jaxwaiter.solver.types import Multipliers

    peak, label = {"gb": 0.0}, {"now": "setup"}
    threading.Thread(target=_guard, args=(args.mem_gb, peak, label), daemon=True).start()
    options = {"exact": SolverOptions(), "exact_step_autodiff": SolverOptions(), "exact_autodiff": SolverOptions(), "exact_no_step_hessian": SolverOptions(), "gn_dynamics": SolverOptions().with_ip(dynamics_curvature=False),
               "gauss_newton": SolverOptions(hessian="gauss_newton")}
    rows = []
    for N in args.N:
        scen = load_scenario(args.scenario).replace(N=N)
        motor, dyn = compliant_problem(scen, t_e=args.t_e)
        n = motor.robot.n_joints
        ns = 3 * n + 1 + dyn.n_extra
        s0 = jax.ShapeDtypeStruct((N + 1, ns), jnp.float64)
        v0 = jax.ShapeDtypeStruct((N, n), jnp.float64)
        shape = jax.eval_shape(lambda s, v, m=motor, d=dyn: stage_constraints(m, s, v, d), s0, v0)
        lam0 = Multipliers(*(jax.ShapeDtypeStruct(a.shape, a.dtype) for a in shape))
        rho0 = jax.ShapeDtypeStruct((), jnp.float64)
        stop = np.asarray(200, np.int32)
        rows_fn = {"node_rows_structured": lambda x, z, p: C.node_derivatives(x, z, p),
                   "node_rows_autodiff": lambda x, z, p: value_jacobian_hessian(lambda y: C.node_rows(y, p), x, z, True)}
        for name in (args.pieces or PIECES) if args.pieces is not None else ():
            label["now"] = f"N = {N} {name}"
            t0 = time.perf_counter()
            if name.startswith("step_curvature"):
                d_c = dyn if name == "step_curvature_structured" else replace(dyn, step_curvature=None)
                lam_c = jax.ShapeDtypeStruct((N, ns), jnp.float64)
                lowered = xla_jit(lambda d, s, v, lam: dynamics.curvature(d, s, v, lam)).lower(d_c, s0, v0, lam_c)
            else:
                z0 = jax.ShapeDtypeStruct((N + 1, len(dyn.row_names)), jnp.float64)
                lowered = xla_jit(lambda s, z, p, f=rows_fn[name]: jax.vmap(lambda x, zz: f(x, zz, p))(s, z)).lower(s0, z0, dyn.params)
            rows.append(_measure(lowered, {"N": N, "variant": name, "substeps": int(dyn.params.compliance.substeps)},
                                 time.perf_counter() - t0, args.compile, peak))
        for name in args.variants:
            opts = options[name]
            dyn_v = {"exact_autodiff": replace(dyn, node_derivatives=None, step_curvature=None),
                     "exact_step_autodiff": replace(dyn, step_curvature=None)}.get(name, dyn)
            carry = jax.eval_shape(lambda s, v, l, r, m=motor, d=dyn_v, o=opts: _start_program(m, d, s, v, l, r, o), s0, v0, lam0, rho0)
            label["now"] = f"N = {N} {name}"
            t0 = time.perf_counter()
            with _no_step_hessian(name == "exact_no_step_hessian"):
                lowered = xla_jit(lambda m, d, c, k, o=opts: _steps_program(m, d, c, k, o)).lower(motor, dyn_v, carry, stop)
            rows.append(_measure(lowered, {"N": N, "variant": name, "substeps": int(dyn.params.compliance.substeps)},
                                 time.perf_counter() - t0, args.compile, peak))
    print("\n| N | curvature | StableHLO (kB) | trace + lower (s) | compile (s) | peak RSS (GB) |\n|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['N']} | {r['variant']} | {r['stablehlo_kB']:.0f} | {r['trace_lower_s']:.1f} | {r.get('compile_s', '')} | {r.get('peak_rss_GB', '')} |")
    if args.out:
        meta = {"scenario": args.scenario, "machine": platform.processor() or platform.machine(), "argv": sys.argv[1:],
                "commit": subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=False).stdout.strip(),
                "cpu_opt_level": os.environ.get("JAXWAITER_CPU_OPT_LEVEL", "default")}
        with open(args.out, "w") as f:
            json.dump({**meta, "rows": rows}, f, indent=2)


if __name__ == "__main__":
    main()
