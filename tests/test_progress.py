"""Progress without host callbacks: the solver's iterations run in chunks of one cacheable
program, and the chunked solve is the single-program solve."""

import io

import numpy as np
import pytest

import jaxwaiter as jw
from jaxwaiter import progress
from jaxwaiter.solver import driver
from test_solver import _spinner



@pytest.fixture(autouse=True)
def _progress_not_quiet():
    """Every test here starts with progress shown: a ``jaxwaiter ... --quiet`` run earlier in
    the same process (another test file's CLI call) leaves the module quiet."""
    progress.configure(quiet=False)
    yield
    progress.configure(quiet=False)


CUP = {"position": [0.0, 0.0], "mass": 0.2, "footprint_radius": 0.03, "mu0": 0.4, "height": 0.05}


def test_chunked_solve_with_progress_equals_the_quiet_and_the_single_program_solve(tmp_path, monkeypatch):
    scen = _spinner(tmp_path, radius=0.2, vel=50.0, jerk=5000.0, cups=[CUP], q_goal=1.5, N=20)
    quiet = jw.solve(scen)
    out = io.StringIO()
    monkeypatch.setenv("JAXWAITER_PROGRESS", "on")
    progress.configure(stream=out)
    try:
        loud = jw.solve(scen, options=jw.SolverOptions(verbose=1))
    finally:
        progress.configure(stream=None)
    lines = [ln for ln in out.getvalue().splitlines() if ln.strip().startswith("iter ")]
    assert quiet.status == jw.Status.CONVERGED, quiet.message
    # one line per evaluated iterate (the start, one per step, the converged point), in order
    assert len(lines) == int(loud.outer_iterations) + 1, out.getvalue()
    assert [int(ln.split()[1]) for ln in lines] == list(range(len(lines)))
    assert all("t_e" in ln and "violation" in ln and "kkt" in ln and "mu" in ln for ln in lines)
    # the same program, one iteration per call or all in one call: the same iterates, bit for bit
    assert int(loud.status) == int(quiet.status) and int(loud.outer_iterations) == int(quiet.outer_iterations)
    np.testing.assert_array_equal(np.asarray(loud.s), np.asarray(quiet.s))
    np.testing.assert_array_equal(np.asarray(loud.v), np.asarray(quiet.v))
    assert float(loud.kkt) == float(quiet.kkt)
    # and the whole loop compiled as one program (``driver.run``, as ``solve_jax`` runs it)
    from jaxwaiter.solver.start import compiled_default_start

    opts = jw.SolverOptions()
    start, _, _ = compiled_default_start(scen, opts)
    st = jw.jit(lambda sc, w: driver.run(sc, *w, opts))(scen, start.warm)
    assert int(st.status) == int(quiet.status) and int(st.outer) == int(quiet.outer_iterations)
    np.testing.assert_allclose(float(st.s[0, -1]), float(quiet.t_e), rtol=1e-12)
    np.testing.assert_allclose(np.asarray(st.v), np.asarray(quiet.v), rtol=1e-9, atol=1e-9 * float(np.max(np.abs(st.v))))


def test_phase_records_its_note_and_is_silent_off_a_terminal(monkeypatch):
    monkeypatch.delenv("JAXWAITER_PROGRESS", raising=False)
    out = io.StringIO()  # not a terminal
    progress.configure(stream=out)
    progress.reset()
    try:
        with progress.phase("compiling thing", kind="compile") as ph:
            ph.note = "from the cache"
        progress.update("  iter 1")
        assert out.getvalue() == ""
        monkeypatch.setenv("JAXWAITER_PROGRESS", "on")
        with progress.phase("compiling other", kind="compile"):
            pass
        progress.update("  iter 2")
        text = out.getvalue()
        assert text.startswith("compiling other: ") and text.endswith("\n  iter 2\n")
        rec = progress.history()
        assert [p.name for p in rec] == ["compiling thing", "compiling other"] and rec[0].note == "from the cache"
        assert progress.summary("compile", "programs").startswith("programs: 2 in ")
        assert "1 from the cache" in progress.summary("compile", "programs")
    finally:
        progress.configure(stream=None)
        progress.reset()


def test_counter_counts_resumed_and_new_items_and_is_silent_off_a_terminal(monkeypatch):
    out = io.StringIO()
    progress.configure(stream=out)
    try:
        monkeypatch.setenv("JAXWAITER_PROGRESS", "off")
        progress.Counter("sweep", 10, done=4).advance(3)
        assert out.getvalue() == ""
        monkeypatch.setenv("JAXWAITER_PROGRESS", "on")
        c = progress.Counter("sweep", 10, done=4)  # a resumed sweep: 4 cases were on disk
        c.advance(3)
        c.advance(3)
    finally:
        progress.configure(stream=None)
    lines = out.getvalue().splitlines()
    assert [ln.split(",")[0] for ln in lines] == ["sweep: 7/10 cases", "sweep: 10/10 cases"], lines
    assert lines[-1].endswith("eta 0 s") and c.done == c.total


def test_a_quiet_command_leaves_progress_as_it_found_it(monkeypatch):
    """`jaxwaiter ... --quiet` called from Python (``cli.main``) silences that command only."""
    import argparse

    from jaxwaiter import cli

    seen = []

    def command(args):
        progress.configure(quiet=args.quiet)
        seen.append(progress.enabled())
        return 0

    def parser():
        p = argparse.ArgumentParser()
        p.add_argument("--quiet", action="store_true")
        p.set_defaults(func=command)
        return p

    monkeypatch.setattr(cli, "build_parser", parser)
    monkeypatch.setenv("JAXWAITER_PROGRESS", "on")
    assert cli.main(["--quiet"]) == 0
    assert seen == [False] and not progress.is_quiet() and progress.enabled()
    progress.configure(quiet=True)
    assert cli.main([]) == 0 and progress.is_quiet()  # restores what it found, quiet included
    progress.configure(quiet=False)
