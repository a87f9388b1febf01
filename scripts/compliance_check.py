"""Flexible joints on the paper scenario: the rigid optimum and the compliance-aware optimum,
each replayed in C MuJoCo on the compliant arm (links driven through spring-dampers by the
planned motor motion, free cups on the link-side tray), and the rigid optimum also in the
rigid replay. Prints a table and writes JSON plus a markdown table.

    python scripts/compliance_check.py [--N 150] [--scenario paper_compliant] [--no-dynamics-curvature] [--out benchmarks/compliance_cpu_DATE]

The compliance-aware solve (``solver.compliant.solve_compliant``, through ``jaxwaiter.solve``)
starts from the default initial guess of the motor problem, slowed down until every link-side
row holds strictly (a slowed rigid optimum is no start: it tilts the tray, and slowed down its
cups slip on the tilted tray), with the exact Newton step (the step's curvature from
``compliance.step_curvature``); ``--no-dynamics-curvature`` leaves the compliant dynamics'
curvature out (``SolverOptions.ip.dynamics_curvature = False``). The residual vibration is measured twice: the row's modal bound
(undamped) and MuJoCo's largest linear acceleration of the tray origin after the stop.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import subprocess
import time
from types import SimpleNamespace

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--N", type=int, default=150)
    ap.add_argument("--scenario", default="paper_compliant")
    ap.add_argument("--out", default=f"benchmarks/compliance_cpu_{datetime.date.today().isoformat()}")
    ap.add_argument("--no-dynamics-curvature", action="store_true", help="the compliance-aware solve without the compliant dynamics' curvature in its Newton step")
    ap.add_argument("--progress", action="store_true", help="the solver's compile phases and iterations as they run")
    args = ap.parse_args()

    import jax

    jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp

    import jaxwaiter as jw
    from jaxwaiter.dynamics import compliance as C
    from jaxwaiter.dynamics.kinematics import tray_pose
    from jaxwaiter.scenario.scenario import load_scenario
    from jaxwaiter.solver.compliant import link_rows, motor_trajectory, solve_compliant
    from jaxwaiter.verification.compliant import verify_compliant

    from jaxwaiter import progress
    from jaxwaiter.solver.options import SolverOptions
    from jaxwaiter.solver.status import Status

    if args.progress:  # the solver's compile phases and one line per iteration, also into a pipe
        os.environ["JAXWAITER_PROGRESS"] = "on"
    opts = SolverOptions(verbose=1 if args.progress else 0)
    t_start = time.perf_counter()
    timings: dict[str, float] = {}

    def phase(name, fn):
        """fn() timed, with a line before and after (flushed: the phases show while they run)."""
        print(f"[{time.perf_counter() - t_start:7.1f} s] {name} ...", flush=True)
        t0 = time.perf_counter()
        out = fn()
        timings[name] = time.perf_counter() - t0
        print(f"[{time.perf_counter() - t_start:7.1f} s] {name}: {timings[name]:.1f} s", flush=True)
        return out

    scen = load_scenario(args.scenario).replace(N=args.N)
    comp = scen.compliance
    rigid_scen = scen.replace(compliance=None)
    rigid = phase("rigid solve", lambda: jw.solve(rigid_scen, options=opts))
    t_rigid_solve = timings["rigid solve"]
    print(f"  rigid: {rigid.message}, t_e {float(rigid.t_e):.5f} s, {int(rigid.inner_iterations)} iterations", flush=True)
    res = phase("compliance-aware solve", lambda: solve_compliant(scen, opts.with_ip(dynamics_curvature=False) if args.no_dynamics_curvature else opts))
    t_flex_solve = timings["compliance-aware solve"]
    sol = res.solution
    print(f"  compliance-aware: {sol.message}, t_e {res.t_e:.5f} s, {int(sol.outer_iterations)} iterations, "
          f"{int(res.dynamics.params.compliance.substeps)} RK4 substeps, compile {float(sol.compile_time):.0f} s, "
          f"iterations {float(sol.solve_time):.0f} s", flush=True)
    progress.configure(quiet=True)
    rows = np.asarray(link_rows(res))
    flex_traj = SimpleNamespace(**motor_trajectory(res))

    rep_rigid = phase("compliant replay of the rigid optimum", lambda: verify_compliant(scen, rigid, comp))
    rep_flex = phase("compliant replay of the compliance-aware optimum", lambda: verify_compliant(scen, flex_traj, comp))
    rigid_replay = phase("rigid replay of the rigid optimum", lambda: jw.verify(rigid_scen, rigid))
    # the rigid optimum's link-side rows on the compliant model (rolled out through the step)
    from jaxwaiter.solver import dynamics as dy

    dyn = res.dynamics
    s_r = jnp.asarray(np.asarray(rigid.s))
    ss = dy.rollout(dyn, jnp.concatenate([s_r[0], dyn.start_extra]), jnp.asarray(np.asarray(rigid.v)))
    rows_rigid = np.asarray(jax.vmap(lambda x: C.node_rows(x, dyn.params))(ss))
    k, n = scen.n_cups, scen.robot.n_joints
    mu0 = np.asarray(scen.cups.mu0, dtype=float)

    def residual(rep):
        """The tray's largest linear acceleration after the stop in the MuJoCo replay (m/s^2)."""
        t = rep["time"]
        dt = t[1] - t[0]
        pos = np.asarray(jax.jit(jax.vmap(lambda q: tray_pose(scen.robot, q).pos))(jnp.asarray(rep["q_link"])))
        acc = (pos[2:] - 2 * pos[1:-1] + pos[:-2]) / dt**2
        return float(np.max(np.linalg.norm(acc[t[1:-1] > rep["t_e"] + dt], axis=1)))

    out = {
        "scenario": args.scenario, "N": args.N, "machine": platform.processor() or platform.machine(),
        "commit": subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip(),
        "stiffness": np.asarray(comp.stiffness).tolist(), "damping": np.asarray(comp.damping).tolist(),
        "residual_acc_max": float(comp.residual_acc_max),
        "natural_frequencies_hz_q0": C.natural_frequencies(scen, comp).tolist(),
        "rigid": {"t_e": float(rigid.t_e), "status": Status(int(rigid.status)).name.lower(), "solve_s": t_rigid_solve,
                  "slip_mm_rigid_replay": np.asarray(rigid_replay.slip_mm)[0].tolist(),
                  "slip_mm_compliant_replay": rep_rigid["slip_mm"].tolist(),
                  "tilt_deg_compliant_replay": rep_rigid["tilt_deg"].tolist(),
                  "friction_demand_over_mu0_compliant_replay": (rep_rigid["friction_demand"] / mu0).tolist(),
                  "link_slip_row_max": float(np.max(rows_rigid[:, k : 2 * k])),
                  "residual_acc_bound": float(C.residual_acceleration(dyn.params, ss[-1], n)),
                  "residual_row": float(rows_rigid[-1, -1]),
                  "residual_acc_mujoco": residual(rep_rigid), "max_deflection_rad": rep_rigid["max_deflection"]},
        "compliant": {"exact_curvature": not args.no_dynamics_curvature, "t_e": res.t_e, "status": Status(int(sol.status)).name.lower(), "message": sol.message, "violation": float(sol.max_violation),
                      "kkt": float(sol.kkt), "solve_s": t_flex_solve, "substeps": int(dyn.params.compliance.substeps),
                      "iterations": int(sol.outer_iterations), "reason": sol.reason,
                      "slip_mm_compliant_replay": rep_flex["slip_mm"].tolist(),
                      "tilt_deg_compliant_replay": rep_flex["tilt_deg"].tolist(),
                      "friction_demand_over_mu0_compliant_replay": (rep_flex["friction_demand"] / mu0).tolist(),
                      "link_slip_row_max": float(np.max(rows[:, k : 2 * k])),
                      "residual_acc_bound": float(C.residual_acceleration(dyn.params, jnp.asarray(res.states[-1]), n)),
                      "residual_row": float(rows[-1, -1]),
                      "residual_acc_mujoco": residual(rep_flex), "max_deflection_rad": rep_flex["max_deflection"]},
    }
    out["price_s"] = out["compliant"]["t_e"] - out["rigid"]["t_e"]
    out["phase_seconds"] = timings
    with open(args.out + ".json", "w") as f:
        json.dump(out, f, indent=2)
    r, c = out["rigid"], out["compliant"]
    fmt = lambda xs: ", ".join(f"{x:.2f}" for x in xs)  # noqa: E731
    lines = [
        f"# Flexible joints on `{args.scenario}`, N = {args.N} (C MuJoCo, CPU)",
        "",
        f"Stiffness {out['stiffness']} N m/rad, damping {out['damping']} N m s/rad, natural frequencies at q0 "
        f"{fmt(out['natural_frequencies_hz_q0'])} Hz; residual limit {out['residual_acc_max']} m/s^2.",
        "",
        "| plan | t_e (s) | status | slip, rigid replay (mm) | slip, compliant replay (mm) | friction demand / mu0, compliant replay | link slip row max | residual acc bound (m/s^2) | residual acc, MuJoCo (m/s^2) |",
        "|---|---|---|---|---|---|---|---|---|",
        f"| rigid optimum | {r['t_e']:.4f} | {r['status']} | {fmt(r['slip_mm_rigid_replay'])} | {fmt(r['slip_mm_compliant_replay'])} | "
        f"{fmt(r['friction_demand_over_mu0_compliant_replay'])} | {r['link_slip_row_max']:+.3f} | {r['residual_acc_bound']:.3f} | {r['residual_acc_mujoco']:.3f} |",
        f"| compliance-aware solve | {c['t_e']:.4f} | {c['status']} | | {fmt(c['slip_mm_compliant_replay'])} | "
        f"{fmt(c['friction_demand_over_mu0_compliant_replay'])} | {c['link_slip_row_max']:+.3f} | {c['residual_acc_bound']:.3f} | {c['residual_acc_mujoco']:.3f} |",
        "",
        f"Compliance-aware solve: {c['message']} ({c['iterations']} iterations, {c['substeps']} RK4 substeps, "
        f"violation {c['violation']:.1e}, KKT {c['kkt']:.1e}, {c['solve_s']:.0f} s with compiles).",
        "",
        f"Price of compliance awareness: {out['price_s']:+.4f} s ({100 * out['price_s'] / r['t_e']:+.1f} %).",
    ]
    with open(args.out + ".md", "w") as f:
        f.write("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
