"""Writing a ``Solution``: solution.json (every array) and feedforward.csv."""

from __future__ import annotations

import csv
import json
import os

import numpy as np

from .solver.status import Status


def _clean(x):
    a = np.asarray(x, dtype=float)
    if a.ndim == 0:
        return float(a) if np.isfinite(a) else None
    return np.where(np.isfinite(a), a, np.nan).tolist()


def solution_to_dict(scenario, sol) -> dict:
    """A JSON-ready dict of a solution: scalars, diagnostics and every array."""
    d = {
        "scenario": scenario.name,
        "status": Status(int(sol.status)).name.lower(),
        "status_code": int(sol.status),
        "message": sol.message,
        "t_e": float(sol.t_e),
        "objective": float(sol.objective),
        "outer_iterations": int(sol.outer_iterations),
        "inner_iterations": int(sol.inner_iterations),
        "solve_time_s": float(sol.solve_time),
        "compile_time_s": float(sol.compile_time),
        "max_violation_nodes": float(sol.max_violation),
        "max_violation_fine_grid": float(sol.max_violation_fine),
        "kkt": float(sol.kkt),
        "stationarity": float(sol.stationarity),
        "complementarity": float(sol.complementarity),
        "active_fractions": sol.active_fractions(),
        "joint_names": list(sol.joint_names),
        "cup_names": list(sol.cup_names),
        "constraint_names": list(sol.constraint_names),
        "N": int(scenario.N),
        "path_following": bool(scenario.path_following),
    }
    for f in ("time", "q", "qd", "qdd", "u", "tau", "wrench", "node_margins", "jerk_margins", "terminal_residual", "s", "v"):
        d[f] = _clean(getattr(sol, f))
    d["multipliers"] = {k: _clean(v) for k, v in sol.multipliers._asdict().items()}
    return d


def write_solution(scenario, sol, out_dir: str) -> dict[str, str]:
    """Write solution.json and feedforward.csv into ``out_dir``."""
    os.makedirs(out_dir, exist_ok=True)
    jpath = os.path.join(out_dir, "solution.json")
    with open(jpath, "w") as fh:
        json.dump(solution_to_dict(scenario, sol), fh)
    cpath = os.path.join(out_dir, "feedforward.csv")
    names = sol.joint_names
    with open(cpath, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["time"] + [f"q_{n}" for n in names] + [f"qd_{n}" for n in names] + [f"qdd_{n}" for n in names] + [f"tau_{n}" for n in names])
        arr = np.column_stack([np.asarray(sol.time), np.asarray(sol.q), np.asarray(sol.qd), np.asarray(sol.qdd), np.asarray(sol.tau)])
        for row in arr:
            w.writerow([f"{x:.10g}" for x in row])
    return {"json": jpath, "csv": cpath}
