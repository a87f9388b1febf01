"""Flexible joints on the paper scenario: the rigid optimum and the compliance-aware optimum,
each replayed in C MuJoCo on the compliant arm (links driven through spring-dampers by the
planned motor motion, free cups on the link-side tray), and the rigid optimum also in the
rigid replay. Prints a table and writes JSON plus a markdown table.

    python scripts/compliance_check.py [--N 40] [--scenario paper_compliant] [--out benchmarks/compliance_cpu_DATE]

The compliance-aware solve (``solver.compliant.solve_compliant``, through ``jaxwaiter.solve``)
starts from the default initial guess of the motor problem, slowed down until every link-side
row holds strictly (a slowed rigid optimum is no start: it tilts the tray, and slowed down its
cups slip on the tilted tray). The residual vibration is measured twice: the row's modal bound
(undamped) and MuJoCo's largest linear acceleration of the tray origin after the stop.
"""

from __future__ import annotations

import argparse
import datetime
import json
import platform
import subprocess
import time
from types import SimpleNamespace

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--N", type=int, default=40)
    ap.add_argument("--scenario", default="paper_compliant")
    ap.add_argument("--out", default=f"benchmarks/compliance_cpu_{datetime.date.today().isoformat()}")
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

    scen = load_scenario(args.scenario).replace(N=args.N)
    comp = scen.compliance
    rigid_scen = scen.replace(compliance=None)
    t0 = time.perf_counter()
    rigid = jw.solve(rigid_scen)
    t_rigid_solve = time.perf_counter() - t0
    t0 = time.perf_counter()
    res = solve_compliant(scen)
    t_flex_solve = time.perf_counter() - t0
    sol = res.solution
    rows = np.asarray(link_rows(res))
    flex_traj = SimpleNamespace(**motor_trajectory(res))

    rep_rigid = verify_compliant(scen, rigid, comp)
    rep_flex = verify_compliant(scen, flex_traj, comp)
    rigid_replay = jw.verify(rigid_scen, rigid)
    # the rigid optimum's link-side rows on the compliant model (rolled out through the step)
    from jaxwaiter.solver import dynamics as dy

    dyn = res.dynamics
    s_r = jnp.asarray(np.asarray(rigid.s))
    ss = dy.rollout(dyn, jnp.concatenate([s_r[0], dyn.start_extra]), jnp.asarray(np.asarray(rigid.v)))
    rows_rigid = np.asarray(jax.vmap(lambda x: C.node_rows(x, dyn.params))(ss))
    k = scen.n_cups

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
        "rigid": {"t_e": float(rigid.t_e), "status": str(rigid.status), "solve_s": t_rigid_solve,
                  "slip_mm_rigid_replay": np.asarray(rigid_replay.slip_mm)[0].tolist(),
                  "slip_mm_compliant_replay": rep_rigid["slip_mm"].tolist(),
                  "tilt_deg_compliant_replay": rep_rigid["tilt_deg"].tolist(),
                  "link_slip_row_max": float(np.max(rows_rigid[:, k : 2 * k])),
                  "residual_acc_bound": float((rows_rigid[-1, -1] + 1.0) * float(comp.residual_acc_max)),
                  "residual_acc_mujoco": residual(rep_rigid), "max_deflection_rad": rep_rigid["max_deflection"]},
        "compliant": {"t_e": res.t_e, "status": str(sol.status), "message": sol.message, "violation": float(sol.max_violation),
                      "kkt": float(sol.kkt), "solve_s": t_flex_solve, "substeps": int(dyn.params.compliance.substeps),
                      "iterations": int(sol.outer_iterations), "reason": sol.reason,
                      "slip_mm_compliant_replay": rep_flex["slip_mm"].tolist(),
                      "tilt_deg_compliant_replay": rep_flex["tilt_deg"].tolist(),
                      "link_slip_row_max": float(np.max(rows[:, k : 2 * k])),
                      "residual_acc_bound": float((rows[-1, -1] + 1.0) * float(comp.residual_acc_max)),
                      "residual_acc_mujoco": residual(rep_flex), "max_deflection_rad": rep_flex["max_deflection"]},
    }
    out["price_s"] = out["compliant"]["t_e"] - out["rigid"]["t_e"]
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
        "| plan | t_e (s) | status | slip, rigid replay (mm) | slip, compliant replay (mm) | link slip row max | residual acc bound (m/s^2) | residual acc, MuJoCo (m/s^2) |",
        "|---|---|---|---|---|---|---|---|",
        f"| rigid optimum | {r['t_e']:.4f} | {r['status']} | {fmt(r['slip_mm_rigid_replay'])} | {fmt(r['slip_mm_compliant_replay'])} | "
        f"{r['link_slip_row_max']:+.3f} | {r['residual_acc_bound']:.3f} | {r['residual_acc_mujoco']:.3f} |",
        f"| compliance-aware optimum | {c['t_e']:.4f} | {c['status']} | | {fmt(c['slip_mm_compliant_replay'])} | "
        f"{c['link_slip_row_max']:+.3f} | {c['residual_acc_bound']:.3f} | {c['residual_acc_mujoco']:.3f} |",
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
