"""Where an interior-point iteration spends its time: each stage of one iteration compiled and
timed alone on the scenario's initial guess (median of 7 runs). Prints a table and writes JSON.

    python scripts/profile_ip.py [--scenario paper] [--N 150] [--out profile_ip.json]
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import jax
import jax.numpy as jnp

import jaxwaiter as jw
from jaxwaiter._xla import jit as xla_jit
from jaxwaiter.problem import integrator_matrices, n_dof, node_constraints
from jaxwaiter.solver import ip, kkt
from jaxwaiter.solver.init import initial_guess
from jaxwaiter.solver.riccati import solve_step
from jaxwaiter.solver.row_derivatives import value_jacobian_hessian


def _time(fn, *args, repeats: int = 7) -> dict:
    t0 = time.perf_counter()
    exe = xla_jit(fn).lower(*args).compile()
    compile_s = time.perf_counter() - t0
    jax.block_until_ready(exe(*args))
    runs = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(exe(*args))
        runs.append(time.perf_counter() - t0)
    return {"compile_s": compile_s, "run_ms": 1e3 * statistics.median(runs)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="paper")
    ap.add_argument("--N", type=int, default=None)
    ap.add_argument("--out", default="profile_ip.json")
    args = ap.parse_args()
    scen = jw.load_scenario(args.scenario)
    if args.N:
        scen = scen.replace(N=args.N)
    n = n_dof(scen)
    g = xla_jit(initial_guess)(scen)
    s, v = g.s, g.v
    c = kkt.constraints(scen, s, v)
    z_node, z_int = jnp.full(c.node.shape, 0.01), jnp.full(c.interval.shape, 0.01)
    lam_t = jnp.zeros(c.terminal.shape)
    d = xla_jit(lambda sc, s_, v_: ip._derivatives(sc, s_, v_, z_node, z_int, True))(scen, s, v)
    model = ip._model(scen, s, d, z_node, z_int, lam_t, 1e6, 1e-4)
    a, b = integrator_matrices(n, scen.N)
    dfc = kkt.defects(scen, s, v)
    stages = {
        "node derivatives, exact Hessian (ip.node_derivatives)": (lambda sc, s_, v_: ip._derivatives(sc, s_, v_, z_node, z_int, True), scen, s, v),
        "node derivatives, Newton-Euler curvature at half the nodes (default)": (
            lambda sc, s_, v_: ip._derivatives(sc, s_, v_, z_node, z_int, True, jw.SolverOptions().ip.hessian_nodes), scen, s, v),
        "node derivatives, plain forward-over-reverse": (
            lambda sc, s_: jax.vmap(lambda x, z: value_jacobian_hessian(lambda y: node_constraints(sc, y), x, z, True))(s_, z_node), scen, s),
        "node derivatives, Jacobians only": (lambda sc, s_, v_: ip._derivatives(sc, s_, v_, z_node, z_int, False), scen, s, v),
        "quadratic model assembly": (lambda sc, s_, d_: ip._model(sc, s_, d_, z_node, z_int, lam_t, 1e6, 1e-4), scen, s, d),
        "Riccati step": (lambda m, dd: solve_step(m, a, b, dd, jnp.zeros(3 * n), 3 * n, jnp.ones(n), jnp.ones(1)), model, dfc),
        "barrier merit, one line-search trial": (lambda sc, s_, v_: ip.barrier_merit(sc, s_, v_, lam_t, 1e6, 1e-4)[0], scen, s, v),
        "stationarity (adjoint of the roll-out)": (lambda sc, s_, d_: ip.stationarity(sc, s_, d_, z_node, z_int, lam_t), scen, s, d),
    }
    res = {"scenario": args.scenario, "N": scen.N, "device": jax.devices()[0].device_kind, "stages": {}}
    print(f"{'stage':70s}{'run (ms)':>10s}{'compile (s)':>13s}")
    for name, (fn, *fargs) in stages.items():
        r = _time(fn, *fargs)
        res["stages"][name] = r
        print(f"{name:70s}{r['run_ms']:10.2f}{r['compile_s']:13.1f}", flush=True)
    with open(args.out, "w") as fh:
        json.dump(res, fh, indent=2)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
