"""CasADi oracle for perturbed scenarios: Ipopt on the reference model of scripts/casadi_waiter.py,
and the reference model's constraint evaluation of given trajectories.

inputs.npz: scenario (str), N (int), params (str: a JSON list of ``with_params`` dictionaries,
one per case), s0 [B, N+1, 3n+1], v0 [B, N, n] (Ipopt's starts), s [B, N+1, 3n+1], v [B, N, n]
(trajectories to check).
outputs.npz, per case: t_e, success, iterations, max_violation of the Ipopt optimum; check_rows
(largest normalised violation of the node and jerk rows and joint bounds of (s, v), by the CasADi
stage function) and check_goal (largest goal residual of (s, v): q in rad, speed and
acceleration as fractions of their limits).
"""

import json
import os
import sys

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
sys.path.insert(0, os.path.join(ROOT, "scripts"))


def check(cw, scen, s, v) -> tuple[float, float]:
    r = scen.robot
    n = r.n_joints
    st = cw.stage_function(scen)
    te = float(s[0, 3 * n])
    rows = []
    for k in range(s.shape[0]):
        gr, gt, gc = (np.asarray(x).ravel() for x in st(s[k, : 3 * n], te))
        rows += [np.abs(gr) - 1.0, np.abs(gt) - 1.0, gc]
    lim = np.asarray(r.qddd_max, dtype=float)
    fin = np.isfinite(lim)
    rows.append((np.abs(v[:, fin]) / te**3 / lim[fin] - 1.0).ravel())
    q = s[:, :n]
    qmax, qmin = np.asarray(r.q_max, dtype=float), np.asarray(r.q_min, dtype=float)
    rows += [(q - qmax[None, :])[:, np.isfinite(qmax)].ravel(), (qmin[None, :] - q)[:, np.isfinite(qmin)].ravel()]
    # the states must follow the integrator from the start
    a, b = cw.integrator_matrices(n, scen.N)
    y = s[0, : 3 * n].copy()
    y0 = np.concatenate([np.asarray(scen.q0, dtype=float), np.zeros(2 * n)])
    defect = [np.abs(y - y0)]
    for k in range(scen.N):
        y = a @ s[k, : 3 * n] + b @ v[k]
        defect.append(np.abs(y - s[k + 1, : 3 * n]))
    ye = np.concatenate([np.asarray(scen.qe, dtype=float), np.zeros(2 * n)])
    e = s[-1, : 3 * n] - ye
    den = np.concatenate([np.ones(n), te * np.where(np.isfinite(r.qd_max), r.qd_max, 1.0),
                          te * te * np.where(np.isfinite(r.qdd_max), r.qdd_max, 1.0)])
    goal = max(float(np.max(np.abs(e) / den)), float(np.max(np.stack(defect) / den[None, :])))
    return float(np.max(np.concatenate(rows))), goal


def main(tmp: str) -> None:
    import jaxwaiter as jw
    from jaxwaiter.studies.params import with_params
    import casadi_waiter as cw

    with np.load(os.path.join(tmp, "inputs.npz")) as f:
        inp = {k: f[k] for k in f.files}
    base = jw.load_scenario(str(inp["scenario"])).replace(N=int(inp["N"]))
    out = {k: [] for k in ("t_e", "success", "iterations", "max_violation", "check_rows", "check_goal")}
    for i, p in enumerate(json.loads(str(inp["params"]))):
        scen = with_params(base, {k: np.asarray(val) for k, val in p.items()})
        n = scen.robot.n_joints
        s0, v0 = inp["s0"][i], inp["v0"][i]
        r = cw.solve(cw.build(scen, float(s0[0, 3 * n]), max_iter=int(inp.get("max_iter", 300))), s0, v0)
        rows, goal = check(cw, scen, inp["s"][i], inp["v"][i])
        for k, val in zip(out, (r["t_e"], r["success"], r["iterations"], r["max_violation"], rows, goal)):
            out[k].append(val)
    np.savez(os.path.join(tmp, "outputs.npz"), **{k: np.asarray(v) for k, v in out.items()})


if __name__ == "__main__":
    main(sys.argv[1])
