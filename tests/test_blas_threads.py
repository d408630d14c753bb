"""numpy's BLAS runs on one thread once the package is imported (smallobs_lite/__init__.py),
unless the user chose a count, and the LiDAR stage computes the same on any count."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

REPORT = ("import json, os, threadpoolctl; print(json.dumps({'env': os.environ.get("
          "'OPENBLAS_NUM_THREADS'), 'blas': [i['num_threads'] for i in "
          "threadpoolctl.threadpool_info() if i['user_api'] == 'blas']}))")


#: OpenBLAS never runs more threads than the process has CPUs.
TWO_CPUS = pytest.mark.skipif(
    len(os.sched_getaffinity(0)) < 2 if hasattr(os, "sched_getaffinity") else
    (os.cpu_count() or 1) < 2, reason="two BLAS threads need two CPUs")


def _child(code: str, **env) -> dict:
    from smallobs_lite._blas import USER_VARIABLES

    e = {k: v for k, v in os.environ.items() if k not in USER_VARIABLES}
    e.update(env)
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=e,
                       timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    return json.loads(r.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("first", ["numpy", "smallobs_lite"])
def test_blas_is_on_one_thread_whichever_loads_first(first):
    other = "smallobs_lite" if first == "numpy" else "numpy"
    got = _child(f"import {first}, {other}; " + REPORT)
    assert got["env"] == "1" and got["blas"] and set(got["blas"]) == {1}, got


@TWO_CPUS
@pytest.mark.parametrize("variable", ["OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS"])
@pytest.mark.parametrize("first", ["numpy", "smallobs_lite"])
def test_a_count_the_user_chose_is_kept(variable, first):
    other = "smallobs_lite" if first == "numpy" else "numpy"
    got = _child(f"import {first}, {other}; " + REPORT, **{variable: "2"})
    assert set(got["blas"]) == {2}, got
    assert got["env"] == ("2" if variable == "OPENBLAS_NUM_THREADS" else None), got


def test_scipys_own_blas_is_on_one_thread_too():
    got = _child("import smallobs_lite, scipy.linalg; " + REPORT)
    assert len(got["blas"]) >= 1 and set(got["blas"]) == {1}, got


SETUP = ("import json, smallobs_lite as sol; r = sol.setup(seed=0, verbose=False); "
         "print(json.dumps({'threads': r.blas_threads, 'user': r.blas_user, "
         "'line': str(r).splitlines()[1], 'problems': r.problems}))")


def test_setup_reports_the_blas_count_and_who_chose_it():
    got = _child(SETUP)
    assert got["threads"] == 1 and got["user"] is False, got
    assert got["line"].startswith("numpy's BLAS threads 1 (set by the package"), got
    assert got["problems"] == [], got


def test_a_variable_numpys_blas_does_not_read_leaves_the_package_count():
    """MKL_NUM_THREADS does not reach an OpenBLAS: the package still limits it to one
    thread, and the report does not call the count the user's."""
    from smallobs_lite._blas import chosen

    assert not chosen("openblas", {"MKL_NUM_THREADS": "4", "BLIS_NUM_THREADS": "4"})
    assert chosen("openblas", {"OMP_NUM_THREADS": "4"}) and chosen("mkl", {"MKL_NUM_THREADS": "4"})
    if "openblas" not in _child("import numpy, threadpoolctl, json; print(json.dumps("
                                "[i['internal_api'] for i in threadpoolctl.threadpool_info()]))"):
        pytest.skip("numpy here is not built on OpenBLAS")
    got = _child(SETUP, MKL_NUM_THREADS="2", BLIS_NUM_THREADS="2")
    assert got["threads"] == 1 and got["user"] is False, got


@TWO_CPUS
def test_setup_reports_a_count_the_user_chose():
    got = _child(SETUP, OMP_NUM_THREADS="2")
    assert got["threads"] == 2 and got["user"] is True, got
    assert got["line"] == "numpy's BLAS threads 2 (your own, from the environment)", got


@TWO_CPUS
def test_the_lidar_stage_is_the_same_on_two_blas_threads():
    code = """
import hashlib, json, warnings
import numpy as np
import smallobs_lite as sol
from smallobs_lite.data.paths import sample_sequence
from smallobs_lite.synth.sensors import full_sweep
import threadpoolctl
warnings.simplefilter("ignore")
seq = sample_sequence("test", 0)
h = hashlib.sha256()
for P in [seq.read_points(k) for k in seq.indices[:4]] + [full_sweep()]:
    r = sol.run_frame(P, calib=seq.calibration)
    for a in (r.obstacle_mask, r.plane, r.road, r.cmap):
        h.update(np.ascontiguousarray(a).tobytes())
print(json.dumps({"hash": h.hexdigest(), "blas": [i["num_threads"] for i in
                  threadpoolctl.threadpool_info() if i["user_api"] == "blas"]}))
"""
    one = _child(code)
    two = _child(code, OPENBLAS_NUM_THREADS="2")
    assert set(one["blas"]) == {1} and set(two["blas"]) == {2}
    assert one["hash"] == two["hash"]
