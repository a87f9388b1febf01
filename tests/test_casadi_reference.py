"""The benchmark's CasADi model (scripts/casadi_waiter.py) must be the same physics as
jaxwaiter's, or the solver comparison would compare two different problems."""

import os
import sys

import jax.numpy as jnp
import numpy as np
import pytest

import jaxwaiter as jw
from jaxwaiter.problem import torques_and_wrenches

casadi = pytest.importorskip("casadi")
sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "scripts"))
from casadi_waiter import node_function  # noqa: E402


@pytest.mark.parametrize("name", ["paper", "panda"])
def test_casadi_node_function_equals_jax(name):
    scen = jw.load_scenario(name)
    f = node_function(scen)
    rng = np.random.default_rng(7)
    n = scen.robot.n_joints
    for _ in range(5):
        q, qd, qdd = rng.uniform(-1, 1, n), rng.uniform(-2, 2, n), rng.uniform(-6, 6, n)
        tau_c, w_c = f(q, qd, qdd)
        tau_j, w_j = torques_and_wrenches(scen, jnp.asarray(q), jnp.asarray(qd), jnp.asarray(qdd))
        np.testing.assert_allclose(np.asarray(tau_c).ravel(), np.asarray(tau_j), rtol=1e-12, atol=1e-10)
        np.testing.assert_allclose(np.asarray(w_c).ravel(), np.asarray(w_j).ravel(), rtol=1e-12, atol=1e-12)
