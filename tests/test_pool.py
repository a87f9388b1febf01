"""The pool of solver lanes (``jaxwaiter.studies.pool``, ``sweep(batching='pool')``): every row
equals the single-case ``jaxwaiter.solve`` of its case (status, reason, t_e, iterations), with
more cases than lanes (refills), a case that fails (infeasible at rest), one that is invalid
(mu0 <= 0) and one that stops at the iteration cap. The cheap one-joint spinner keeps the
compiles short."""

import json

import numpy as np
import pytest

import jaxwaiter as jw
from jaxwaiter.errors import JaxwaiterError
from jaxwaiter.scenario.scenario import scenario_from_dict
from jaxwaiter.solver.options import SolverOptions
from jaxwaiter.studies.pool import CasePool
from jaxwaiter.studies.sweep import sweep
from test_studies import SPINNER_URDF

# queue order: two solvable, infeasible (the cup slips at the start, held at rest: a certificate), invalid,
# two solvable
MU0 = np.array([0.3, 0.45, 1e-8, -1.0, 0.6, 0.8])
LANES = 2


@pytest.fixture(scope="module")
def spinner(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("pool")
    (tmp / "spinner.urdf").write_text(SPINNER_URDF)
    cup = {"position": [0.0, 0.0], "mass": 0.2, "footprint_radius": 0.03, "mu0": 0.4, "height": 0.05}
    return scenario_from_dict({"robot": {"file": str(tmp / "spinner.urdf"), "ee_link": "plate", "limits": {"qddd_max": [5000.0]}},
                               "tray": {"extent": [-0.3, 0.3, -0.3, 0.3]}, "cups": [cup], "start": {"q": [0.0]},
                               "goal": {"q": [1.5]}, "ocp": {"N": 16, "k": 0.0}}, base_dir=str(tmp))


@pytest.fixture(scope="module")
def capped(spinner):
    """Options whose iteration cap stops the slowest solvable case and the per-case solves under
    them. A case of k Newton steps needs k + 1 iterations (the last one's stopping test takes no
    step), so a cap of k stops the slowest case and lets every faster one converge."""
    free = [jw.solve(jw.with_params(spinner, {"mu0": m}), options=SolverOptions()) for m in MU0 if m > 0.01]
    its = sorted(int(s.inner_iterations) for s in free)
    assert all(int(s.status) == int(jw.Status.CONVERGED) for s in free)
    assert its[0] < its[-1]  # else the queue could not end in every way
    opts = SolverOptions().with_ip(max_iterations=its[-1])
    refs = {float(m): jw.solve(jw.with_params(spinner, {"mu0": m}), options=opts) for m in MU0 if m > 0.0}
    return opts, refs, its


@pytest.fixture(scope="module")
def pooled(spinner, capped, tmp_path_factory):
    opts, _, _ = capped
    out = tmp_path_factory.mktemp("pool_sweep")
    res = sweep(spinner, mu0=MU0, batching="pool", chunk_size=LANES, options=opts, out=str(out), progress=False)
    return res, out


def test_pool_rows_equal_single_solves(pooled, capped):
    res, _ = pooled
    opts, refs, its = capped
    seen = set()
    for row in res.rows:
        mu = row["mu0"]
        if mu <= 0.0:
            assert row["status"] == "invalid" and "mu0" in row["reason"] and row["t_e"] is None
            continue
        ref = refs[mu]
        assert row["status_code"] == int(ref.status), (mu, row, ref.reason)
        assert row["reason"] == ref.reason
        assert row["iterations"] == int(ref.inner_iterations)
        assert row["t_e"] == pytest.approx(float(ref.t_e), rel=1e-9)
        assert row["max_violation"] == pytest.approx(float(ref.max_violation), rel=1e-6, abs=1e-12)
        seen.add(row["status"])
    # the queue's cases ended in every way: converged, infeasible, at the cap, invalid
    assert {"converged", "infeasible", "max_iterations"} <= seen, seen
    infeasible = [r for r in res.rows if r["status"] == "infeasible"]
    assert len(infeasible) == 1 and infeasible[0]["mu0"] == 1e-8 and infeasible[0]["iterations"] == 0
    # mu0 = 1e-8: the cup slides and twists at rest (the certificate names the worst of those rows)
    reason = infeasible[0]["reason"]
    assert "certified" in reason and ("slip:cup1" in reason or "twist:cup1" in reason), reason
    cap_rows = [r for r in res.rows if r["status"] == "max_iterations"]
    assert cap_rows and all(r["iterations"] == opts.ip.max_iterations for r in cap_rows)
    assert all(r["reason"].startswith(f"limit {opts.ip.max_iterations} interior-point iterations") for r in cap_rows)
    # never converged with a violated constraint
    assert all(r["max_violation"] <= opts.tol_feas for r in res.rows if r["status"] == "converged")


def test_pool_writes_rows_as_cases_stop_and_resumes(pooled, spinner, capped):
    res, out = pooled
    opts, _, _ = capped
    lines = [json.loads(x) for x in (out / "rows.jsonl").read_text().splitlines()]
    assert sorted(r["case"] for r in lines) == list(range(len(MU0)))
    again = sweep(spinner, mu0=MU0, batching="pool", chunk_size=LANES, options=opts, out=str(out), progress=False)
    assert json.dumps(again.rows) == json.dumps(res.rows)  # everything read back (NaN included), nothing solved again
    assert len((out / "rows.jsonl").read_text().splitlines()) == len(MU0)


def test_pool_counts_the_iterations_its_lanes_used(spinner, capped, pooled):
    """Run the same queue through a CasePool (the sweep's programs, already compiled): the
    iterations it accounts for are the rows' iterations, and the slots it ran cover them."""
    opts, _, _ = capped
    res, _ = pooled
    pool = CasePool(spinner, {"mu0": MU0}, opts, lanes=LANES, chunk_iterations=8)
    harvests = list(pool.run())
    cases = np.concatenate([h.cases for h in harvests])
    assert sorted(cases.tolist()) == list(range(len(MU0)))
    used = sum(r["iterations"] for r in res.rows)
    assert pool.stats.lane_iterations == used
    assert used <= pool.stats.slot_iterations == pool.stats.pieces * LANES * 8
    assert pool.stats.compile_seconds == 0.0  # one program per structure, lane count and options


def test_pool_rejects_bad_settings(spinner):
    with pytest.raises(JaxwaiterError, match="lanes"):
        CasePool(spinner, {"mu0": MU0}, lanes=0)
    with pytest.raises(JaxwaiterError, match="chunk_iterations"):
        CasePool(spinner, {"mu0": MU0}, chunk_iterations=0)
    with pytest.raises(JaxwaiterError, match="batching"):
        sweep(spinner, mu0=MU0, batching="queue", progress=False)


def test_cli_sweep_takes_the_pool_batching():
    from jaxwaiter.cli import build_parser

    args = build_parser().parse_args(["sweep", "paper", "--mu0", "0.3,0.5", "--out", "x", "--batching", "pool"])
    assert args.batching == "pool"
