"""Every course notebook: committed without outputs, and executed top to bottom headless.

Each notebook runs in a fresh kernel whose working directory is a temporary folder, so
an import that only works from the repository root fails here.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

NOTEBOOKS = sorted((Path(__file__).resolve().parents[1] / "notebooks").glob("*.ipynb"))
#: Wall-clock limit per notebook [s] on 2 cores; a chapter that needs longer must say
#: why here (and cut its work for the suite, as numpy-tutorials do, not skip).
LIMIT_S = {"default": 300}
CELL_TIMEOUT_S = 300


def test_notebooks_exist():
    names = [p.name for p in NOTEBOOKS]
    assert "00_setup_check.ipynb" in names


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_committed_without_outputs(path):
    nb = nbformat.read(path, as_version=4)
    dirty = [i for i, c in enumerate(nb.cells)
             if c.cell_type == "code" and (c.get("outputs") or c.get("execution_count"))]
    assert not dirty, f"{path.name}: cells {dirty} have outputs; clear them before committing"


@pytest.mark.notebook
@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_notebook_runs(path, tmp_path, monkeypatch):
    monkeypatch.setenv("MPLBACKEND", "Agg")
    monkeypatch.setenv("SMALLOBS_TEST", "1")
    nb = nbformat.read(path, as_version=4)
    client = NotebookClient(nb, timeout=CELL_TIMEOUT_S, kernel_name="python3",
                            resources={"metadata": {"path": str(tmp_path)}})
    t0 = time.perf_counter()
    client.execute()
    elapsed = time.perf_counter() - t0
    limit = LIMIT_S.get(path.name, LIMIT_S["default"])
    print(f"{path.name}: {elapsed:.1f} s")
    assert elapsed <= limit, f"{path.name} took {elapsed:.0f} s, limit {limit} s"
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])
              if o.get("output_type") == "error"]
    assert not errors
    assert os.getcwd() != str(tmp_path)  # the kernel, not pytest, ran in tmp_path
