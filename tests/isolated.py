"""Run a test oracle that loads a foreign native library (PyTorch, CasADi) in a fresh Python
process, so that library never shares the test process with XLA.

Why: keeping the oracles' libraries (their own OpenMP, BLAS, libstdc++ and allocator hooks)
out of the process that compiles XLA programs is cheap insurance. (CI's crashes inside XLA,
first blamed on them, came from vm.max_map_count: README, "Memory mappings".) The oracle is a script in ``tests/oracles`` that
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
