"""Run a test oracle that loads a foreign native library (PyTorch, CasADi) in a fresh Python
process, so that library never shares the test process with XLA.

Why: CI's test process segfaulted twice inside XLA (compiling, and serialising, a large solver
program) after PyTorch and CasADi had been loaded into it, while the same tests pass alone.
Keeping the oracles' libraries (their own OpenMP, BLAS, libstdc++ and allocator hooks) out of
the process that compiles is cheap insurance. The oracle is a script in ``tests/oracles`` that
reads ``inputs.npz`` and writes ``outputs.npz`` in a scratch directory.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))


def run_oracle(script: str, timeout: float = 600, **inputs) -> dict:
    """Run ``tests/oracles/<script>`` on ``inputs`` (arrays or strings); return its outputs."""
    with tempfile.TemporaryDirectory() as tmp:
        np.savez(os.path.join(tmp, "inputs.npz"), **{k: np.asarray(v) for k, v in inputs.items()})
        env = dict(os.environ, PYTHONPATH=os.pathsep.join([os.path.dirname(HERE), os.environ.get("PYTHONPATH", "")]))
        proc = subprocess.run([sys.executable, os.path.join(HERE, "oracles", script), tmp], capture_output=True, text=True,
                              timeout=timeout, env=env)
        if proc.returncode != 0:
            raise RuntimeError(f"oracle {script} failed (exit {proc.returncode}):\n{proc.stdout}\n{proc.stderr}")
        with np.load(os.path.join(tmp, "outputs.npz")) as f:
            return {k: f[k] for k in f.files}


def in_fresh_process(request, timeout: float = 2400) -> bool:
    """Run the calling test again in a fresh ``pytest`` process; True in the parent (which then
    returns: the child's assertions decided), False in the child (which runs the test body).

    For the one test whose XLA compile crashed CI's worker twice (exit 139 serial, SIGABRT under
    xdist: the path-following paper solver compiled after the rest of test_solver), while the same
    test passes alone (peak 4.5 GB, 214 s compile): a fresh process is the state it passes in.
    """
    if os.environ.get("JAXWAITER_IN_FRESH_PROCESS") == request.node.nodeid:
        return False
    root = os.path.dirname(HERE)
    env = dict(os.environ, JAXWAITER_IN_FRESH_PROCESS=request.node.nodeid)
    proc = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:xdist", "-p", "no:cacheprovider", request.node.nodeid],
                          cwd=root, capture_output=True, text=True, timeout=timeout, env=env)
    assert proc.returncode == 0, f"{request.node.nodeid} in a fresh process (exit {proc.returncode}):\n{proc.stdout[-6000:]}\n{proc.stderr[-3000:]}"
    return True
