"""CasADi oracle: the benchmark's node function and contact conditions (scripts/casadi_waiter.py)
of a built-in scenario at given states, under a named contact model.

inputs.npz: scenario (str), contact_model (str), q, qd, qdd [B, n]; outputs.npz: tau [B, n],
wrench [B, 6k], margins [B, k, 4] (lift, slip, tip, twist).
"""

import os
import sys

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
sys.path.insert(0, os.path.join(ROOT, "scripts"))


def main(tmp: str) -> None:
    import jaxwaiter as jw
    import casadi as ca
    import jax.numpy as jnp
    from casadi_waiter import contact_rows, node_function

    from jaxwaiter._pytree import replace
    from jaxwaiter.dynamics.contact import contact_model_coupling

    with np.load(os.path.join(tmp, "inputs.npz")) as f:
        name, model, q, qd, qdd = str(f["scenario"]), str(f["contact_model"]), f["q"], f["qd"], f["qdd"]
    scen = jw.load_scenario(name)
    scen = replace(scen, slip_twist_coupling=jnp.asarray(contact_model_coupling(model)))
    fn = node_function(scen)
    taus, wrenches, margins = [], [], []
    for i in range(q.shape[0]):
        tau, w = fn(q[i], qd[i], qdd[i])
        taus.append(np.asarray(tau).ravel())
        wrenches.append(np.asarray(w).ravel())
        w = ca.DM(w)
        margins.append([[float(r) for r in contact_rows(scen, c, w[6 * c : 6 * c + 6, :])] for c in range(scen.n_cups)])
    np.savez(os.path.join(tmp, "outputs.npz"), tau=np.stack(taus), wrench=np.stack(wrenches), margins=np.asarray(margins))


if __name__ == "__main__":
    main(sys.argv[1])
