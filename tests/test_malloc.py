"""The package's allocator settings (smallobs_lite._malloc): what they change is page
faults, counted by the kernel, not what is computed."""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys

import pytest

from smallobs_lite import _malloc

GLIBC = platform.system() == "Linux" and platform.libc_ver()[0] == "glibc"

# Eight 1 MiB temporaries alive at once, then all freed, as a stage's numpy expressions
# do: glibc's defaults give the freed top of the heap back to the system (more than its
# trim threshold) and fault every page in again on the next round.
FAULTS = """
import ctypes, json, resource, sys
# 4 KiB pages, whatever the host's transparent huge pages: with them "always", glibc's
# heap would fault in 2 MiB at a time (PR_SET_THP_DISABLE = 41).
ctypes.CDLL(None).prctl(41, 1, 0, 0, 0)
import numpy as np
import smallobs_lite
from smallobs_lite import _malloc

def round_():
    arrays = [np.ones(1 << 17) for _ in range(8)]  # 8 x 1 MiB, written
    return sum(float(a[-1]) for a in arrays)

for _ in range(3):
    round_()
r0 = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for _ in range(20):
    round_()
faults = (resource.getrusage(resource.RUSAGE_SELF).ru_minflt - r0) / 20
print(json.dumps({"faults": faults, "state": _malloc.STATE}))
"""


def _child(**env):
    base = {k: v for k, v in os.environ.items() if k not in _malloc.USER_VARIABLES
            + ("SMALLOBS_MALLOC", "GLIBC_TUNABLES", "LD_PRELOAD")}
    r = subprocess.run([sys.executable, "-c", FAULTS], env={**base, **env},
                       capture_output=True, text=True, timeout=120, check=True)
    return json.loads(r.stdout.strip().splitlines()[-1])


@pytest.mark.skipif(not GLIBC, reason="the settings are glibc's")
def test_the_package_keeps_freed_temporaries_mapped_and_the_user_can_opt_out():
    tuned, system = _child(), _child(SMALLOBS_MALLOC="system")
    assert tuned["state"].startswith("glibc, mmap threshold 32 MiB, trim threshold 256 MiB")
    assert system["state"] == "the C library's settings (SMALLOBS_MALLOC=system)"
    # 8 MiB is 2,048 pages: glibc's defaults fault most of them in again on every round
    assert system["faults"] > 1000, system
    assert tuned["faults"] < 20, tuned
    mine = _child(MALLOC_TRIM_THRESHOLD_="131072")
    assert mine["state"] == "the C library's settings (MALLOC_TRIM_THRESHOLD_ is set)"
    assert mine["faults"] > 1000, mine


def test_a_users_allocator_choice_is_left_alone():
    choice = _malloc.users_choice
    assert choice({"SMALLOBS_MALLOC": " System "}) == "SMALLOBS_MALLOC=system"
    for v in _malloc.USER_VARIABLES:
        assert choice({v: "2"}) == f"{v} is set"
    assert choice({"GLIBC_TUNABLES": "glibc.cpu.x86_rep_movsb_threshold=1:"
                   "glibc.malloc.trim_threshold=1"}) == "GLIBC_TUNABLES sets glibc.malloc"
    # LD_PRELOAD: any entry, separated by spaces or colons, not only the last
    for pre in ("/usr/lib/x86_64-linux-gnu/libjemalloc.so.2 /usr/lib/libfoo.so",
                "libfoo.so:/opt/lib/libjemalloc.so.2"):
        assert choice({"LD_PRELOAD": pre}) == ("another allocator is preloaded "
                                               "(LD_PRELOAD: libjemalloc.so.2)")
    assert "libtcmalloc_minimal.so.4" in choice({"LD_PRELOAD": "libtcmalloc_minimal.so.4"})
    assert "libhoard.so" in choice({"LD_PRELOAD": "/x/libhoard.so"})
    # an unrelated tunable, preload, or SMALLOBS_MALLOC value is not a choice of allocator
    assert choice({"GLIBC_TUNABLES": "glibc.cpu.hwcaps=-AVX512F", "LD_PRELOAD": "libfoo.so",
                   "SMALLOBS_MALLOC": "package", "MALLOC_PERTURB_": "7"}) is None
    assert _malloc.configure({"SMALLOBS_MALLOC": "system"}) == (
        "the C library's settings (SMALLOBS_MALLOC=system)")


def test_setup_and_bench_say_which_settings_are_in_force():
    from smallobs_lite.course.environment import SetupReport
    from smallobs_lite.optional import allocator_state

    assert allocator_state() == _malloc.STATE
    text = str(SetupReport(versions={}, blas_threads=1))
    assert f"memory allocator: {_malloc.STATE}" in text.splitlines()
