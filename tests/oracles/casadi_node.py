"""CasADi oracle: the reference model of scripts/casadi_waiter.py on a built-in scenario.

inputs.npz: scenario (str), contact_model (str), N (int), q, qd, qdd [B, n], s [B, 3n+1] (normalised node states),
and optionally solve (int, nonzero: solve the OCP with Ipopt from s0 [N+1, 3n+1], v0 [N, n]).
outputs.npz: tau [B, n], wrench [B, 6k] of the node function; g_rates, g_tau, g_cups, g_cups_norms [B, .]
of the stage function at s; with solve: t_e, success, max_violation of the Ipopt optimum.
"""

import os
import sys

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
sys.path.insert(0, os.path.join(ROOT, "scripts"))


def main(tmp: str) -> None:
    import jaxwaiter as jw
    import casadi_waiter as cw

    with np.load(os.path.join(tmp, "inputs.npz")) as f:
        inp = {k: f[k] for k in f.files}
    scen = jw.load_scenario(str(inp["scenario"])).replace(N=int(inp["N"]), contact_model=str(inp["contact_model"]))
    n = scen.robot.n_joints
    fn, st, st_norms = cw.node_function(scen), cw.stage_function(scen), cw.stage_function(scen, "norms")
    out = {k: [] for k in ("tau", "wrench", "g_rates", "g_tau", "g_cups", "g_cups_norms")}
    for i in range(inp["q"].shape[0]):
        tau, w = fn(inp["q"][i], inp["qd"][i], inp["qdd"][i])
        gr, gt, gc = st(inp["s"][i, : 3 * n], inp["s"][i, 3 * n])
        gc_norms = st_norms(inp["s"][i, : 3 * n], inp["s"][i, 3 * n])[2]
        for k, val in zip(out, (tau, w, gr, gt, gc, gc_norms)):
            out[k].append(np.asarray(val).ravel())
    res = {k: np.stack(v) for k, v in out.items()}
    if int(inp.get("solve", 0)):
        s0, v0 = inp["s0"], inp["v0"]
        r = cw.solve(cw.build(scen, float(s0[0, 3 * n])), s0, v0)
        res.update(t_e=r["t_e"], success=r["success"], max_violation=r["max_violation"])
    np.savez(os.path.join(tmp, "outputs.npz"), **res)


if __name__ == "__main__":
    main(sys.argv[1])
