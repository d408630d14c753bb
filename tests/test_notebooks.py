"""Every course notebook: committed without outputs, and executed top to bottom headless.

Each notebook runs in a fresh kernel whose working directory is a temporary folder, so
an import that only works from the repository root fails here.
"""

from __future__ import annotations

import json
import os
import re
import time
from pathlib import Path

import nbformat
import pytest

from .notebook_client import CourseNotebookClient
from .prose_numbers import unsourced_numbers

NOTEBOOKS = sorted((Path(__file__).resolve().parents[1] / "notebooks").glob("*.ipynb"))
#: Wall-clock limit per notebook [s] on 2 cores; a chapter that needs longer must say
#: why here (and cut its work for the suite, as numpy-tutorials do, not skip).
#: The course data are made before the notebooks run (conftest.course_data_first, as
#: `python -m smallobs_lite course-data` makes them for a learner). 06 then trains for
#: about a minute (53 s idle): the chapter's point is a real, if small, training run, on
#: every core (TrainParams.threads). Spinning torch threads beside another job once made 06
#: run for more than 12 min; with idle threads sleeping (OMP_WAIT_POLICY, set by the
#: package) a training step on two threads beside such a job takes 1.1x one thread's. On
#: 64x128 crops 06 takes 86 s idle and 125-127 s in a fresh-clone CI run (2026-12-24), so
#: it has the default limit (it had 600 s while it took 182 s idle and up to 340 s in CI).
LIMIT_S = {"default": 300}
#: A code cell that draws: it shows a figure, calls a plotting helper of the package or
#: draws an image (a widget cell shows a widget instead, and is not one).
#: What a drawn figure leaves: a matplotlib PNG, plotly's figure (chapter 01's 3-D scan), or
#: a widget whose callback draws into it (chapter 05's slider: the figure is the widget's).
FIGURE_MIMES = {"image/png", "application/vnd.plotly.v1+json",
                "application/vnd.jupyter.widget-view+json"}
DRAWS = re.compile(r"plt\.show\(\)|plotting\.\w+\(|\.imshow\(|plt\.subplots\(")
#: Per cell [s]: what nbclient waits before it calls a cell hung. Chapter 06's training
#: cell (53 s idle) may take its notebook's whole limit: beside other tests (pytest -n 2,
#: as `bash setup.sh test` runs them on 2 cores) the chapter ran 1.5x its idle time (125 s
#: against 86 s, fresh-clone CI); other cells have the default. A wait for the kernel is sliced
#: (tests/notebook_client.py), so a missed wake-up does not cost a whole cell timeout.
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
    # nbformat 4.5 cells carry an id; a cell without one is invalid (nbformat warns and
    # will refuse), and JupyterLab re-writes the whole file on first save.
    nbformat.validate(nb)
    raw = json.loads(path.read_text(encoding="utf-8"))  # nbformat.read adds missing ids
    missing = [i for i, c in enumerate(raw["cells"]) if not c.get("id")]
    assert not missing, f"{path.name}: cells {missing} have no id"


@pytest.mark.notebook
@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_notebook_runs(path, tmp_path, monkeypatch, course_data_first):
    """Top to bottom in a fresh kernel with the inline backend, as JupyterLab runs it:
    every cell that draws must leave an image (a figure that raised, was closed or went to
    another backend shows nothing to the learner), and every number in the prose is one
    of the run's or names its source."""
    monkeypatch.setenv("MPLBACKEND", "module://matplotlib_inline.backend_inline")
    nb = nbformat.read(path, as_version=4)
    limit = LIMIT_S.get(path.name, LIMIT_S["default"])
    client = CourseNotebookClient(nb, timeout=max(CELL_TIMEOUT_S, limit),
                                  kernel_name="python3",
                                  resources={"metadata": {"path": str(tmp_path)}})
    t0 = time.perf_counter()
    client.execute()
    elapsed = time.perf_counter() - t0
    print(f"{path.name}: {elapsed:.1f} s")
    assert elapsed <= limit, f"{path.name} took {elapsed:.0f} s, limit {limit} s"
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])
              if o.get("output_type") == "error"]
    assert not errors
    assert os.getcwd() != str(tmp_path)  # the kernel, not pytest, ran in tmp_path
    blank = [i for i, c in enumerate(nb.cells) if c.cell_type == "code"
             and DRAWS.search(c.source)
             and not any(FIGURE_MIMES & set(o.get("data", {})) for o in c.get("outputs", []))]
    assert not blank, f"{path.name}: cells {blank} draw but show no image"
    for c in nb.cells:  # the teacher copy holds the solutions: every checker says correct
        if c.cell_type == "code" and c.source.startswith("check_"):
            text = "".join(o.get("data", {}).get("text/plain", "") for o in c.outputs)
            assert ": correct" in text, (path.name, c.source, text)
    # Every number in the prose is in the run's output or names its source (the rule:
    # tests/prose_numbers.py, notebooks/README.md "Numbers in the prose").
    stray = unsourced_numbers(nb)
    assert not stray, f"{path.name}: prose numbers that no output shows and no source " \
        "names:\n" + "\n".join(f"  cell {i}: {q} in: {s[:160]}" for i, q, s in stray)


SETUP_CELL = "import smallobs_lite as sol\n\nreport = sol.setup(seed=0)"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_every_chapter_starts_with_the_one_setup_cell(path):
    nb = nbformat.read(path, as_version=4)
    first = next(c for c in nb.cells if c.cell_type == "code")
    assert first.source == SETUP_CELL, f"{path.name}: first code cell differs"


def _execute(nb, cwd, timeout=CELL_TIMEOUT_S):
    client = CourseNotebookClient(nb, timeout=timeout, kernel_name="python3",
                                  resources={"metadata": {"path": str(cwd)}})
    client.execute()
    return nb


@pytest.fixture(scope="module")
def student_copy_dir(tmp_path_factory):
    from smallobs_lite.course.exercises import student_copy

    out = tmp_path_factory.mktemp("student") / "course"
    student_copy(out)
    return out


STUDENT_NOTEBOOKS = [p for p in NOTEBOOKS if any(
    c.metadata.get("exercise") for c in nbformat.read(p, as_version=4).cells)]


@pytest.mark.notebook
@pytest.mark.parametrize("path", STUDENT_NOTEBOOKS, ids=lambda p: p.name)
def test_student_copy_runs_and_reports_not_attempted(path, student_copy_dir, tmp_path,
                                                     monkeypatch, course_data_first):
    """The student version (stubs in place of solutions) runs top to bottom; every checker
    says "not attempted". Chapters that train or score many frames shorten their runs
    (SMALLOBS_QUICK)."""
    monkeypatch.setenv("MPLBACKEND", "Agg")
    monkeypatch.setenv("SMALLOBS_QUICK", "1")
    nb = nbformat.read(student_copy_dir / path.name, as_version=4)
    first = next(c.metadata["exercise"] for c in nb.cells if c.metadata.get("exercise"))
    # A student asks for help from a cell of the copy: hint() and solution() are in scope.
    nb.cells.append(nbformat.v4.new_code_cell(
        f"assert hint({first!r}) and 'def {first}' in solution({first!r})"))
    nb = _execute(nb, tmp_path)
    checks = [c for c in nb.cells if c.cell_type == "code" and c.source.startswith("check_")]
    wanted = sum(bool(c.metadata.get("exercise")) for c in nb.cells)
    assert len(checks) == wanted >= 1, (len(checks), wanted)
    for c in checks:
        text = "".join(o.get("data", {}).get("text/plain", "") for o in c.outputs)
        assert "not attempted" in text, (c.source, text)
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])
              if o.get("output_type") == "error"]
    assert not errors


def test_course_timing_script_prints_each_notebook(tmp_path):
    import subprocess
    import sys

    root = Path(__file__).resolve().parents[1]
    r = subprocess.run([sys.executable, str(root / "tools" / "time_course.py"),
                        str(root / "notebooks" / "00_setup_check.ipynb")],
                       capture_output=True, text=True, timeout=300, cwd=tmp_path,
                       env={**os.environ, "MPLBACKEND": "Agg"})
    assert r.returncode == 0, r.stderr[-2000:]
    lines = [ln for ln in r.stdout.splitlines() if ln.startswith(("00_setup_check", "total"))]
    assert len(lines) == 2 and float(lines[0].split()[1]) > 0, r.stdout


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_every_chapter_has_objectives_summary_and_next(path):
    nb = nbformat.read(path, as_version=4)
    text = "\n".join(c.source for c in nb.cells if c.cell_type == "markdown")
    heads = [ln.strip() for ln in text.splitlines() if ln.startswith("## ")]
    assert "## Objectives" in heads, f"{path.name}: no Objectives section"
    assert "## Summary" in heads, f"{path.name}: no Summary section"
    assert heads.index("## Objectives") < heads.index("## Summary")
    assert "**Next:**" in text or "Next: **" in text, f"{path.name}: does not say what comes next"
