"""The benchmark's CasADi model (scripts/casadi_waiter.py) must be the same physics as
jaxwaiter's, or the solver comparison would compare two different problems."""

import importlib.util

import jax.numpy as jnp
import numpy as np
import pytest
from isolated import run_oracle

import jaxwaiter as jw
from jaxwaiter.problem import torques_and_wrenches

if importlib.util.find_spec("casadi") is None:
    pytest.skip("casadi is not installed", allow_module_level=True)


@pytest.mark.parametrize("name", ["paper", "panda"])
def test_casadi_node_function_equals_jax(name):
    scen = jw.load_scenario(name)
    rng = np.random.default_rng(7)
    n = scen.robot.n_joints
    q, qd, qdd = rng.uniform(-1, 1, (5, n)), rng.uniform(-2, 2, (5, n)), rng.uniform(-6, 6, (5, n))
    # CasADi runs in its own process (tests/isolated.py says why)
    ref = run_oracle("casadi_node.py", scenario=name, q=q, qd=qd, qdd=qdd)
    for i in range(q.shape[0]):
        tau_j, w_j = torques_and_wrenches(scen, jnp.asarray(q[i]), jnp.asarray(qd[i]), jnp.asarray(qdd[i]))
        np.testing.assert_allclose(ref["tau"][i], np.asarray(tau_j), rtol=1e-12, atol=1e-10)
        np.testing.assert_allclose(ref["wrench"][i], np.asarray(w_j).ravel(), rtol=1e-12, atol=1e-12)
