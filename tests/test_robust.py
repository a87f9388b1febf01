"""Robustness on hard instances: seeded perturbations of the paper and UR5e scenarios (cup
masses, centre-of-mass heights, positions, mu0 down to 0.02, speed / acceleration limits, torque
limits down to just above the static load), each also solved by the independent CasADi + Ipopt
model (scripts/casadi_waiter.py, in its own process: tests/isolated.py).

One N, so every case of a robot runs the same compiled programs (the numbers are traced through
``with_params``). Ipopt starts from jaxwaiter's optimum where jaxwaiter converged (it then
certifies that point, or finds a better one) and from the default start otherwise."""

import json

import jax
import numpy as np
import pytest
from isolated import run_oracle
from robust_cases import make_cases

import jaxwaiter as jw
from jaxwaiter.solver.init import initial_guess
from jaxwaiter.studies.params import with_params

pytest.importorskip("casadi")

N = 12
CASES = (("paper", 1, 1), ("ur5e", 2, 5))
"""(scenario, seed, cases): the first cases of each seed's sequence (``robust_cases.make_cases``);
a case stopped at the iteration cap costs 200 iterations (about 9 s for the paper scenario at
N = 12 on the 2-core CPU), and as many again with the retry at every node (``ip.exact_retry``,
whose programs compile on first use), which bounds how many fit the suite's time budget."""


@pytest.fixture(scope="module")
def results():
    out = {}
    guess = jax.jit(initial_guess)
    for name, seed, n_cases in CASES:
        base = jw.load_scenario(name).replace(N=N)
        cases = make_cases(base, n_cases, seed)
        sols, s0, v0 = [], [], []
        for p in cases:
            sc = with_params(base, p)
            sol = jw.solve(sc)
            sols.append(sol)
            if int(sol.status) == jw.Status.CONVERGED:
                s0.append(np.asarray(sol.s)), v0.append(np.asarray(sol.v))
            else:
                g = guess(sc)
                s0.append(np.asarray(g.s)), v0.append(np.asarray(g.v))
        ref = run_oracle("casadi_cases.py", scenario=name, N=N, params=json.dumps([{k: v.tolist() for k, v in p.items()} for p in cases]),
                         s0=np.stack(s0), v0=np.stack(v0), s=np.stack([np.asarray(x.s) for x in sols]),
                         v=np.stack([np.asarray(x.v) for x in sols]))
        out[name] = (cases, sols, ref)
    return out


def _rows(results):
    for name, (cases, sols, ref) in results.items():
        for i, sol in enumerate(sols):
            yield name, i, sol, {k: ref[k][i] for k in ref}


def test_no_false_success_and_every_failure_says_why(results):
    n = 0
    for name, i, sol, ref in _rows(results):
        n += 1
        status = jw.Status(int(sol.status))
        if status == jw.Status.CONVERGED:
            # re-checked by the CasADi model's own constraint evaluation at the nodes
            assert float(ref["check_rows"]) <= 1e-6, (name, i, float(ref["check_rows"]))
            assert float(ref["check_goal"]) <= 1e-6, (name, i, float(ref["check_goal"]))
            if bool(ref["success"]):
                # as short as Ipopt's optimum, or shorter
                assert float(sol.t_e) <= float(ref["t_e"]) * (1 + 1e-4), (name, i, float(sol.t_e), float(ref["t_e"]))
        else:
            assert sol.reason, (name, i, status)
            if status == jw.Status.INFEASIBLE:
                assert "certified" in sol.reason, (name, i, sol.reason)
    assert n == sum(c[2] for c in CASES)


def test_no_false_failure(results):
    """Every case of the suite's selection that Ipopt solves also converges here. On the full 40
    cases at N = 12 (docs/benchmarks.md, hard instances: smooth cup rows) 3 paper cases and 1
    UR5e case still stop without converging, all within 0.15 % of Ipopt's t_e."""
    false = [(name, i, jw.Status(int(sol.status)).name, float(ref["t_e"])) for name, i, sol, ref in _rows(results)
             if int(sol.status) != jw.Status.CONVERGED and bool(ref["success"]) and float(ref["max_violation"]) <= 1e-6]
    assert not false, false
