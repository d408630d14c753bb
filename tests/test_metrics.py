"""IDR, iFDR, PDR and mIoU on hand-made masks with known answers."""

from __future__ import annotations

import numpy as np
import pytest

from smallobs_lite.data.labels import obstacle_instances
from smallobs_lite.evaluation.segmentation import SegmentationMetrics, frame_counts


def scene():
    """10x10 label: road below row 5, off-road above; two obstacles on the road."""
    lab = np.zeros((10, 10), np.uint8)
    lab[5:] = 1
    lab[6:8, 1:3] = 2  # obstacle A: 4 px
    lab[6:9, 6:9] = 7  # obstacle B: 9 px (kind 7, merged into class 2)
    return lab


def test_instances_use_four_connectivity():
    m = np.zeros((5, 5), bool)
    m[1, 1] = m[2, 2] = True  # diagonal neighbours: two instances
    assert obstacle_instances(m)[1] == 2


def test_known_answers():
    lab = scene()
    pred = np.where(lab >= 2, 1, lab).astype(np.uint8)  # no obstacle predicted at all
    pred[6, 1] = 2  # 1 of A's 4 px (25 % >= 20 %): A detected
    pred[6:8, 6] = 2  # 2 of B's 9 px (22 %): B detected
    pred[2, 2] = 2  # a false component on off-road
    pred[9, 0] = 2  # a false component on road
    c = frame_counts(pred, lab)
    assert c["instances"] == 2 and c["detected"] == 2
    assert c["pred_components"] == 4 and c["false_components"] == 2
    m = SegmentationMetrics()
    m.add(pred, lab)
    r = m.result()
    assert r["idr"] == 1.0 and r["ifdr"] == 0.5
    assert r["pdr"] == pytest.approx(3 / 13)
    # IoUs by hand from the masks above.
    gt_road = (lab == 1).sum()
    pred_road = (pred == 1).sum()
    inter_road = ((lab == 1) & (pred == 1)).sum()
    assert r["iou"]["road"] == pytest.approx(inter_road / (gt_road + pred_road - inter_road))
    assert r["iou"]["obstacle"] == pytest.approx(3 / (13 + 5 - 3))
    assert r["miou"] == pytest.approx(np.mean(list(r["iou"].values())))
    # The authors' iFDR ignores the false component on off-road.
    a = SegmentationMetrics(restrict_to_road=True)
    a.add(pred, lab)
    assert a.result()["ifdr"] == pytest.approx(1 / 3)


def test_twenty_percent_rule_and_dataset_vs_per_frame():
    lab = scene()
    pred = np.where(lab >= 2, 1, lab).astype(np.uint8)
    pred[6, 6] = 2  # 1 of 9 px of B: 11 % -> not detected
    m = SegmentationMetrics()
    m.add(pred, lab)  # frame 1: A missed, B missed -> 0 / 2
    one = np.zeros((10, 10), np.uint8)
    one[0, 0] = 2
    m.add(one, one)  # frame 2: its one instance detected -> 1 / 1
    m.add(np.zeros((4, 4), np.uint8), np.zeros((4, 4), np.uint8))  # no instances
    r = m.result()
    assert r["idr"] == pytest.approx(1 / 3)  # dataset-wide
    assert r["idr_per_frame"] == pytest.approx((0 + 1) / 2)  # authors' per-frame mean


def test_idr_by_band_and_bad_input():
    lab = scene()
    pred = lab.copy()
    m = SegmentationMetrics()
    m.add(pred, lab, instance_distance=lambda mask: 5.0 if mask[:, :4].any() else 33.0)
    bands = {b["band"]: b for b in m.result()["idr_by_band"]}
    assert bands["0-10 m"]["instances"] == 1 and bands["30-40 m"]["idr"] == 1.0
    assert bands["0-10 m"]["pdr"] == 1.0 and np.isnan(bands["50-60 m"]["pdr"])
    # Half of the near instance predicted road: its band's PDR halves, the far one's not.
    near = np.argwhere((lab >= 2) & (np.arange(lab.shape[1])[None, :] < 4))
    half = pred.copy()
    half[tuple(near[: len(near) // 2].T)] = 1
    m = SegmentationMetrics()
    m.add(half, lab, instance_distance=lambda mask: 5.0 if mask[:, :4].any() else 33.0)
    bands = {b["band"]: b for b in m.result()["idr_by_band"]}
    assert bands["0-10 m"]["pdr"] == (len(near) - len(near) // 2) / len(near)
    assert bands["30-40 m"]["pdr"] == 1.0
    with pytest.raises(ValueError, match="label values must be 0-9"):
        frame_counts(pred, np.full((10, 10), 12, np.uint8))
    with pytest.raises(ValueError, match="differ in size"):
        frame_counts(pred[:5], lab)


def test_bootstrap_over_obstacles_and_the_covered_split():
    from smallobs_lite.evaluation.segmentation import bootstrap_idr

    # obstacle A seen 10 times, always found; B seen twice, never: IDR 10/12
    rows = [("A", True)] * 10 + [("B", False)] * 2
    lo, hi = bootstrap_idr(rows)
    assert lo == 0.0 and hi == 1.0  # two obstacles: resampling can draw only A or only B
    assert bootstrap_idr(rows) == (lo, hi)  # seeded
    many = [(i, i % 2 == 0) for i in range(200)]
    lo, hi = bootstrap_idr(many)
    assert lo < 0.5 < hi and hi - lo < 0.2
    label = np.zeros((20, 20), np.uint8)
    label[2:5, 2:5] = 2
    label[12:15, 12:15] = 2
    pred = label.copy()
    pred[12:15, 12:15] = 1
    cov = np.zeros_like(label, bool)
    cov[3, 3] = True
    m = SegmentationMetrics()
    m.add(pred, label, covered=cov, instance_key=lambda mask: int(mask.nonzero()[0][0]))
    r = m.result()
    assert r["idr_covered"] == 1.0 and r["idr_uncovered"] == 0.0
    assert r["instances_covered"] == 1 and r["obstacles"] == 2
