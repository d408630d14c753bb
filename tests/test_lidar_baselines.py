"""The RANSAC and Conv-1D LiDAR baselines and the LiDAR-level evaluation."""

from __future__ import annotations

import numpy as np

from smallobs_lite.data import load_split
from smallobs_lite.data.paths import samples_root
from smallobs_lite.evaluation.lidar import evaluate_lidar, format_lidar_table
from smallobs_lite.lidar.baselines import range_image, ransac_obstacles, train_conv1d
from smallobs_lite.synth import lidar_only_scans

from .test_breakpoints import ground_ring


def test_ransac_finds_a_box_on_the_ground():
    # Rings 3 (-9 deg) and 4 (-7 deg) cross a 50 cm box 10.5 m ahead, 9 and 46 cm up.
    rings = [ground_ring(ring=r, box=(10.5, 0.2, 0.5), noise=0.01) for r in range(8)]
    pts = np.vstack(rings)
    box = (pts[:, 0] > 0) & (pts[:, 0] < 10.7) & (np.abs(pts[:, 1]) < 0.5) & (pts[:, 2] > -1.7)
    pred = ransac_obstacles(pts, road="none")
    assert box.sum() > 5
    assert pred[box].mean() > 0.8 and pred[~box].mean() < 0.01


def test_range_image_cells():
    pts = ground_ring(ring=2)
    feat, cell = range_image(pts)
    assert feat.shape == (5, 16, 1800)
    assert (cell[:, 0] == 2).all() and len(np.unique(cell[:, 1])) == len(pts)
    assert feat[4, 2].sum() == len(pts) and feat[4, 3].sum() == 0


def test_conv1d_trains_and_detects():
    scans, labels = lidar_only_scans(seed=77, sequences=5, frames=20)
    det = train_conv1d(scans, labels, epochs=15, seed=0)
    probs = det.probabilities(scans[0])
    assert probs.shape == (len(scans[0]),) and 0 <= probs.min() and probs.max() <= 1
    res = evaluate_lidar(load_split(samples_root(), "test")[:1],
                         {"conv1d": det})
    assert res["conv1d"]["tp"] > 0  # finds some obstacle returns on unseen scenes
    table = format_lidar_table(res)
    assert "conv1d" in table and "0-10 m" in table


def test_conv1d_is_the_same_whatever_torch_threads_the_process_has():
    import torch

    scans, labels = lidar_only_scans(seed=78, sequences=2, frames=5)
    before = torch.get_num_threads()
    probs = []
    try:
        for ambient in (1, 2):
            torch.set_num_threads(ambient)
            det = train_conv1d(scans, labels, epochs=2, seed=0)
            probs.append(det.probabilities(scans[0]))
            assert torch.get_num_threads() == ambient
    finally:
        torch.set_num_threads(before)
    np.testing.assert_array_equal(probs[0], probs[1])
