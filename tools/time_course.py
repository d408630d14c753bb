"""Execute every course notebook top to bottom headless and print the time of each.

Usage: python tools/time_course.py [--student] [NOTEBOOK ...]

Each notebook runs in a fresh kernel in a temporary working directory (as in the test
suite); nothing is written back. The first run also generates the course data into
cache/ (chapter 06), which the times include. ``--student`` times the student copy
(stubs in place of the solutions). Exits non-zero if a notebook fails.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import nbformat

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from tests.notebook_client import CourseNotebookClient  # noqa: E402 - after the path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("notebooks", nargs="*", help="default: notebooks/*.ipynb")
    ap.add_argument("--student", action="store_true", help="time the student copy")
    args = ap.parse_args(argv)
    os.environ.setdefault("MPLBACKEND", "Agg")
    paths = [Path(p) for p in args.notebooks] or sorted((ROOT / "notebooks").glob("*.ipynb"))
    if args.student:
        from smallobs_lite.course.exercises import student_copy

        out = Path(tempfile.mkdtemp(prefix="smallobs-student-")) / "course"
        student_copy(out)
        paths = [out / p.name for p in paths]
    total, failed = 0.0, []
    print(f"{'notebook':<44} {'seconds':>8}")
    for p in paths:
        nb = nbformat.read(p, as_version=4)
        with tempfile.TemporaryDirectory() as cwd:
            client = CourseNotebookClient(nb, timeout=900, kernel_name="python3",
                                          resources={"metadata": {"path": cwd}})
            t0 = time.perf_counter()
            try:
                client.execute()
                status = ""
            except Exception as e:  # noqa: BLE001 - report and go on with the others
                status = f"  FAILED: {type(e).__name__}"
                failed.append(p.name)
            dt = time.perf_counter() - t0
        total += dt
        print(f"{p.name:<44} {dt:8.1f}{status}", flush=True)
    print(f"{'total':<44} {total:8.1f}  ({total / 60:.1f} min, {os.cpu_count()} cores)")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
