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


@pytest.mark.parametrize("name,model", [("paper", "coupled"), ("paper", "paper"), ("panda", "coupled")])
def test_casadi_node_function_equals_jax(name, model):
    """Torques, cup wrenches and the four contact conditions of CasADi's model against
    jaxwaiter's, under the named contact model (the benchmark solves the scenario's own)."""
    from jaxwaiter._pytree import replace
    from jaxwaiter.dynamics.contact import contact_margins, contact_model_coupling

    scen = jw.load_scenario(name)
    scen = replace(scen, slip_twist_coupling=jnp.asarray(contact_model_coupling(model)))
    rng = np.random.default_rng(7)
    n = scen.robot.n_joints
    q, qd, qdd = rng.uniform(-1, 1, (5, n)), rng.uniform(-2, 2, (5, n)), rng.uniform(-6, 6, (5, n))
    # CasADi runs in its own process (tests/isolated.py says why)
    ref = run_oracle("casadi_node.py", scenario=name, contact_model=model, q=q, qd=qd, qdd=qdd)
    slip_gap = []
    for i in range(q.shape[0]):
        tau_j, w_j = torques_and_wrenches(scen, jnp.asarray(q[i]), jnp.asarray(qd[i]), jnp.asarray(qdd[i]))
        np.testing.assert_allclose(ref["tau"][i], np.asarray(tau_j), rtol=1e-12, atol=1e-10)
        np.testing.assert_allclose(ref["wrench"][i], np.asarray(w_j).ravel(), rtol=1e-12, atol=1e-12)
        m = contact_margins(w_j, scen.cups, slip_twist_coupling=scen.slip_twist_coupling)
        np.testing.assert_allclose(ref["margins"][i], np.stack([m.lift, m.slip, m.tip, m.twist], axis=-1), rtol=1e-10, atol=1e-12)
        slip_gap.append(np.asarray(m.slip - contact_margins(w_j, scen.cups, slip_twist_coupling=0.0).slip))
    # the coupled model's slip rows are not the paper's (the comparison would not see a wrong model)
    assert (np.max(np.abs(slip_gap)) > 1e-3) == (model == "coupled")
