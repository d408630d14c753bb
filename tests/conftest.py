"""Shared fixtures: every file the tests read is written by the tests themselves."""

from __future__ import annotations

import numpy as np
import pytest

from smallobs_lite.data import T_CAM_LIDAR_AXES, Calibration, write_frame
from smallobs_lite.geometry import matrix_to_quat, so3_exp


def small_calibration(width=64, height=48) -> Calibration:
    K = [[50.0, 0.0, width / 2], [0.0, 50.0, height / 2], [0.0, 0.0, 1.0]]
    T = T_CAM_LIDAR_AXES.copy()
    T[:3, 3] = [0.0, -0.1, -0.05]
    return Calibration(K=K, T_cam_lidar=T, width=width, height=height, source="test")


def random_scan(rng: np.random.Generator, n=200) -> np.ndarray:
    pts = np.zeros((n, 5), dtype=np.float32)
    pts[:, 0] = rng.uniform(2, 30, n)
    pts[:, 1] = rng.uniform(-10, 10, n)
    pts[:, 2] = rng.uniform(-1.5, 1.0, n)
    pts[:, 3] = rng.uniform(0, 255, n)
    pts[:, 4] = rng.integers(0, 16, n)
    return pts


@pytest.fixture
def calib() -> Calibration:
    return small_calibration()


@pytest.fixture
def make_sequence(tmp_path):
    """Factory writing a small sequence in the Small Obstacle layout; returns its path."""

    def make(name="seq_a", frames=3, labelled=(0, 2), odometry_start=0, with_calib=True,
             root=None):
        rng = np.random.default_rng(7)
        base = (root or tmp_path) / name
        cal = small_calibration()
        scans = []
        for k in range(frames):
            img = rng.integers(0, 255, (cal.height, cal.width, 3), dtype=np.uint8)
            lab = None
            if k in labelled:
                lab = rng.integers(0, 3, (cal.height, cal.width), dtype=np.uint8)
            pts = random_scan(rng)
            scans.append(pts)
            write_frame(base, k, img, pts, label=lab)
            R = so3_exp([0.0, 0.0, 0.1 * k])
            odo = np.concatenate([[k * 1.0, 0.5 * k, 0.0], matrix_to_quat(R)])
            (base / "odometry").mkdir(exist_ok=True)
            np.save(base / "odometry" / f"{k + odometry_start:010d}.npy", odo)
        if with_calib:
            cal.save(base / "calib.json")
        return base

    return make


@pytest.fixture(scope="session")
def course_data_first():
    """The course data set, made before a notebook runs (as `python -m smallobs_lite
    course-data` makes it for a learner): no notebook cell waits for the generator, so a
    chapter's limit measures the chapter, not the data. Each pytest-xdist worker asks
    before its first notebook; ``course_data``'s lock makes one of them generate the set
    while another waits, and the others go on with tests that need no course data."""
    from smallobs_lite.synth.course import course_data
    return course_data(progress=False)


def pytest_collection_modifyitems(config, items):
    """The notebooks first: they are the longest tests (the course data and chapter 06
    about 3 min each beside the other worker), and started first on one worker they leave
    the short ones to fill the other workers' time (pytest-xdist's worksteal takes waiting
    tests from the end of a busy worker's queue), instead of ending the run alone."""
    items.sort(key=lambda item: item.get_closest_marker("notebook") is None)
