"""Every notebook in notebooks/ runs end to end (reduced size: JAXWAITER_QUICK=1)."""

import glob
import os

import pytest

import nbformat
from nbclient import NotebookClient
from nbclient.exceptions import DeadKernelError

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
NOTEBOOKS = sorted(glob.glob(os.path.join(ROOT, "notebooks", "*.ipynb")))


def test_there_are_notebooks():
    names = [os.path.basename(p) for p in NOTEBOOKS]
    for want in ("01_paper_reproduction.ipynb", "02_sweeps.ipynb", "03_layout_design.ipynb", "05_compliance_obstacles.ipynb"):
        assert want in names


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[os.path.basename(p) for p in NOTEBOOKS])
def test_notebook_runs(path, tmp_path, monkeypatch):
    monkeypatch.setenv("JAXWAITER_QUICK", "1")
    # run in a scratch directory so that the outputs do not land in the checkout; a kernel that
    # dies gets one fresh kernel (insurance; README, "Memory mappings"), nothing else does
    for attempt in range(2):
        nb = nbformat.read(path, as_version=4)
        try:
            NotebookClient(nb, timeout=1800, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}}).execute()
            break
        except DeadKernelError:
            if attempt:
                raise
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", []) if o.get("output_type") == "error"]
    assert not errors, errors
