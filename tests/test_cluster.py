"""Sweeps on a Ray cluster: one local Ray instance with two worker processes (2 CPUs) for the
whole file, and the one-joint spinner (N = 16, cheap to compile) as the problem.

The rows of a cluster sweep are those of the same sweep in one process; a worker that dies on
its chunk loses no row and duplicates none; a driver killed mid-sweep is resumed by a rerun with
the same arguments; bad addresses and a missing Ray give one-line errors.
"""

import json
import subprocess
import sys
import time

import numpy as np
import pytest
import ray
from test_cli import SPINNER_TOML
from test_studies import SPINNER_URDF

import jaxwaiter as jw
from jaxwaiter.errors import ClusterError, ScenarioError
from jaxwaiter.studies import cluster
from jaxwaiter.studies.cluster import ClusterOptions, cluster_options, import_ray
from jaxwaiter.studies.rows import RowStore
from jaxwaiter.studies.sweep import sweep

OK = (int(jw.Status.CONVERGED), int(jw.Status.ACCEPTABLE))
# one case of the sweep is invalid (mu0 < 0): its row says so, the sweep goes on
MUS = [0.3, 0.35, 0.4, -0.1, 0.45, 0.5, 0.55, 0.6]
TWO = ClusterOptions(address="auto", cpu_workers=2)  # the process is connected: "auto" uses that connection



@pytest.fixture(scope="module")
def spinner_file(tmp_path_factory):
    d = tmp_path_factory.mktemp("spinner")
    (d / "spinner.urdf").write_text(SPINNER_URDF)
    (d / "spinner.toml").write_text(SPINNER_TOML)
    return str(d / "spinner.toml")


@pytest.fixture(scope="module")
def scen(spinner_file):
    return jw.load_scenario(spinner_file)


@pytest.fixture(scope="module")
def reference(scen):
    """The sweep in this process (the persistent cache it fills serves the workers)."""
    res = sweep(scen, mu0=MUS, chunk_size=2, progress=False)
    assert res.rows[3]["status"] == "invalid" and "mu0" in res.rows[3]["reason"]
    assert all(s in OK for i, s in enumerate(res.status) if i != 3)
    return res


@pytest.fixture(scope="module")
def gcs_address():
    """A local Ray instance with two CPUs, shared by the file; the address other drivers join."""
    ray.init(num_cpus=2, include_dashboard=False, object_store_memory=100 * 2**20, logging_level="WARNING")
    yield ray.get_runtime_context().gcs_address
    ray.shutdown()


def _rows(path):
    return [json.loads(x) for x in open(path).read().splitlines() if x.strip()]


def _check_rows(rows, reference):
    """One row per case, equal to the single-process sweep's."""
    cases = [r["case"] for r in rows]
    assert sorted(cases) == list(range(reference.n_cases)), cases
    by_case = {r["case"]: r for r in rows}
    for i, ref in enumerate(reference.rows):
        got = by_case[i]
        assert got["status"] == ref["status"] and got["mu0"] == ref["mu0"], (got, ref)
        if ref["t_e"] is None:
            assert got["t_e"] is None
        else:
            assert got["t_e"] == pytest.approx(ref["t_e"], rel=1e-9)


def test_cluster_rows_equal_the_single_process_sweep_with_a_worker_killed_on_its_chunk(scen, reference, gcs_address, tmp_path,
                                                                                     monkeypatch, capfd):
    """Two workers; the first to receive a chunk exits on it (its process ends: Ray reports the
    actor dead): the chunk is handed out again, and every case has one row, equal to the sweep in
    this process. (The fault-free path is the rerun of the driver test below.)"""
    marker = tmp_path / "worker-exited"
    monkeypatch.setenv("JAXWAITER_CLUSTER_FAIL_ONCE", str(marker))
    out = tmp_path / "sw"
    res = sweep(scen, mu0=MUS, chunk_size=2, out=str(out), cluster=TWO, progress=False)
    assert marker.exists()  # a worker claimed the marker and exited on its chunk
    assert "worker was lost" in capfd.readouterr().err
    np.testing.assert_allclose(res.t_e, reference.t_e, rtol=1e-9)  # NaN where the case is invalid, in both
    assert list(res.status) == list(reference.status)
    _check_rows(_rows(out / "rows.jsonl"), reference)
    # a rerun finds every row on disk and starts no worker
    monkeypatch.setattr(cluster, "solve_on_cluster", lambda *a, **k: pytest.fail("a complete sweep was sent to the cluster"))
    again = sweep(scen, mu0=MUS, chunk_size=2, out=str(out), cluster=TWO, progress=False)
    np.testing.assert_array_equal(again.t_e, res.t_e)
    assert len(_rows(out / "rows.jsonl")) == len(MUS)


def _cli(spinner_file, out, address, mus="0.3,0.35,0.4,-0.1,0.45,0.5,0.55,0.6"):
    return [sys.executable, "-m", "jaxwaiter.cli", "sweep", spinner_file, "--mu0", mus, "--chunk-size", "1",
            "--out", str(out), "--ray", address, "--no-plots", "--quiet"]


def test_a_driver_killed_mid_sweep_is_resumed_by_a_rerun(spinner_file, reference, gcs_address, tmp_path):
    out = tmp_path / "sw"
    rows_path = out / "rows.jsonl"
    proc = subprocess.Popen(_cli(spinner_file, out, gcs_address), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline and proc.poll() is None:
        if rows_path.exists() and rows_path.read_text().count("\n") >= 1:
            break
        time.sleep(0.01)
    proc.kill()  # SIGKILL: no cleanup in the driver; Ray ends its workers
    _, err = proc.communicate()
    n_before = len([x for x in rows_path.read_text().splitlines() if x.strip()])
    assert 1 <= n_before < len(MUS), (n_before, err[-2000:])
    res = subprocess.run(_cli(spinner_file, out, gcs_address), capture_output=True, text=True, timeout=600, check=False)
    assert res.returncode == 1, res.stderr[-3000:]  # 1: one case (mu0 < 0) is not solved
    assert f"7/{len(MUS)} cases solved" in res.stdout
    _check_rows(_rows(rows_path), reference)


def test_bad_addresses_and_a_missing_ray_give_one_line_errors(spinner_file, tmp_path, monkeypatch, capsys):
    from jaxwaiter.cli import main

    for bad in ("nonsense", "ray://host-without-port", "10.0.0.1:99999"):
        assert main(["sweep", spinner_file, "--mu0", "0.4", "--out", str(tmp_path / "a"), "--ray", bad]) == 2
        err = capsys.readouterr().err
        assert err.startswith(f"jaxwaiter: error: cluster = {bad!r} is invalid") and err.count("\n") == 1, err
    with pytest.raises(ScenarioError, match="devices"):
        sweep(jw.load_scenario(spinner_file), mu0=[0.4], devices=[None], cluster="local")
    with pytest.raises(ClusterError, match="cpu_workers"):
        cluster_options(ClusterOptions(cpu_workers=-1))
    monkeypatch.setitem(sys.modules, "ray", None)  # as if Ray were not installed
    with pytest.raises(ClusterError, match=r"pip install 'jaxwaiter\[cluster\]'"):
        import_ray()
    # a fresh process: importing jaxwaiter does not import Ray, and no head at the address is
    # exit status 2 with one line naming it
    code = ("import sys, jaxwaiter; assert 'ray' not in sys.modules; from jaxwaiter.cli import main; "
            f"sys.exit(main(['sweep', {spinner_file!r}, '--mu0', '0.4', '--out', {str(tmp_path / 'b')!r}, '--ray', 'ray://127.0.0.1:1']))")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, check=False)
    assert res.returncode == 2, res.stderr[-2000:]
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "no Ray head answers at 127.0.0.1:1" in lines[0] and "ray start --head" in lines[0], res.stderr


def test_row_store_drops_cut_off_and_repeated_rows(tmp_path):
    meta = {"fingerprint": "abc"}
    store = RowStore(str(tmp_path), meta)
    assert store.add([{"case": 0, "t_e": 1.0}, {"case": 1, "t_e": 2.0}, {"case": 0, "t_e": 9.0}]) == 2
    path = tmp_path / "rows.jsonl"
    # an interruption left a repeated row and half a row (no newline) at the end
    path.write_text(path.read_text() + json.dumps({"case": 1, "t_e": 2.0}) + "\n" + '{"case": 2, "t_')
    again = RowStore(str(tmp_path), meta)
    assert sorted(again.rows) == [0, 1] and again.rows[0]["t_e"] == 1.0
    assert again.add([{"case": 2, "t_e": 3.0}, {"case": 1, "t_e": 5.0}]) == 1
    assert [r["case"] for r in _rows(path)] == [0, 1, 2]  # the file holds each case once, every line whole
    assert not again.missing(0, 3) and again.missing(0, 4)
    with pytest.raises(ScenarioError, match="out"):
        RowStore(str(tmp_path), {"fingerprint": "other"})
