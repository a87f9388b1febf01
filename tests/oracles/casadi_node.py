"""CasADi oracle: the benchmark's node function (scripts/casadi_waiter.py) of a built-in
scenario at given states.

inputs.npz: scenario (str), q, qd, qdd [B, n]; outputs.npz: tau [B, n], wrench [B, 6k].
"""

import os
import sys

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
sys.path.insert(0, os.path.join(ROOT, "scripts"))


def main(tmp: str) -> None:
    import jaxwaiter as jw
    from casadi_waiter import node_function

    with np.load(os.path.join(tmp, "inputs.npz")) as f:
        name, q, qd, qdd = str(f["scenario"]), f["q"], f["qd"], f["qdd"]
    fn = node_function(jw.load_scenario(name))
    taus, wrenches = [], []
    for i in range(q.shape[0]):
        tau, w = fn(q[i], qd[i], qdd[i])
        taus.append(np.asarray(tau).ravel())
        wrenches.append(np.asarray(w).ravel())
    np.savez(os.path.join(tmp, "outputs.npz"), tau=np.stack(taus), wrench=np.stack(wrenches))


if __name__ == "__main__":
    main(sys.argv[1])
