"""The operating point: full-resolution classes, the sweep, the choice on validation, and
selection that no degenerate predictor wins."""

from __future__ import annotations

import numpy as np
import pytest

from smallobs_lite.data import load_split
from smallobs_lite.data.paths import samples_root
from smallobs_lite.evaluation.operating import (
    OperatingPoint,
    PointScore,
    choose_point,
    classes_at,
    classes_of,
    obstacle_probability,
    sweep_frame,
    sweep_table,
)
from smallobs_lite.segmenter.inputs import build_set
from smallobs_lite.segmenter.train import validate_at_point


def _logits(p_obstacle: np.ndarray, road: np.ndarray) -> np.ndarray:
    """(3, h, w) logits whose softmax gives ``p_obstacle`` and road where ``road``."""
    p = np.clip(p_obstacle, 1e-4, 1 - 1e-4)
    z = np.zeros((3,) + p.shape, np.float32)
    z[2] = np.log(p / (1 - p))
    z[1] = np.where(road, 2.0, -2.0)
    z[0] = np.where(road, -2.0, 2.0)
    # softmax(z)[2] = e^z2 / (e^z2 + e^2 + e^-2): shift z2 so that it equals p.
    z[2] += np.log(np.exp(2.0) + np.exp(-2.0))
    return z


def test_probability_classes_and_minimum_size():
    p = np.zeros((4, 8), np.float32)
    p[1, 1] = 0.9
    z = _logits(p, np.ones((4, 8), bool))
    up, road = obstacle_probability(z, (16, 32))
    assert up.shape == (16, 32) and road.all()
    # Bilinear: full-resolution pixel centres lie 1/8 and 3/8 of a coarse pixel from its
    # centre, so the peak is 0.9 * (7/8)^2 and a lone coarse pixel no longer paints 4 x 4.
    assert up.max() == pytest.approx(0.9 * 0.875 ** 2, abs=0.01) and up.min() < 0.01
    few = classes_at(up, road, OperatingPoint(0.5, 1))
    assert (few == 2).sum() == 4
    assert (classes_at(up, road, OperatingPoint(0.5, 200)) == 2).sum() == 0
    assert (classes_of(z, (16, 32), None) == 2).sum() == 16  # arg-max, nearest
    with pytest.raises(ValueError, match="threshold"):
        OperatingPoint(1.5, 1)
    with pytest.raises(ValueError, match="min_pixels"):
        OperatingPoint(0.5, 0)


def _sweep_whole_frame(p, label, thresholds):
    """sweep_frame's record, labelled over the whole frame at every threshold (scipy,
    not OpenCV): (sizes, then per threshold the sorted component areas, the sorted
    overlaps and the sorted (instance, area of its component, pixels) pairs)."""
    from scipy.ndimage import label as cc

    four = np.array([[0, 1, 0], [1, 1, 1], [0, 1, 0]])
    ids, n = cc(label == 2, structure=four)
    out = [np.bincount(ids.ravel(), minlength=n + 1)[1:]]
    for t in thresholds:
        comp, m = cc(p >= t, structure=four)
        area = np.bincount(comp.ravel(), minlength=m + 1)[1:]
        on = (ids > 0) & (comp > 0)
        ov = np.bincount(comp[on] - 1, minlength=m)
        uniq, cnt = np.unique(np.stack([ids[on], comp[on]], 1), axis=0, return_counts=True)
        pairs = sorted((int(i) - 1, int(area[c - 1]), int(k))
                       for (i, c), k in zip(uniq, cnt, strict=True))
        out += [sorted(area.tolist()), sorted(ov.tolist()), pairs]
    return out


def test_sweep_labels_each_threshold_as_the_whole_frame_would():
    """sweep_frame labels each threshold's mask inside its own bounding box and the
    instances inside theirs: the same components, areas, overlaps and pairs as labelling
    the whole frame, on empty, full and scattered masks near the borders."""
    rng = np.random.default_rng(3)
    ts = (0.05, 0.3, 0.6, 0.95)
    for k in range(60):
        H, W = rng.integers(1, 40, 2)
        p = (rng.random((H, W)) ** rng.uniform(0.3, 6)).astype(np.float32)
        if k % 10 < 2:  # nothing, then everything above every threshold
            p[:] = 0.99 * (k % 10)
        # Obstacle kinds 2-9 (merged into class 2), road and off-road.
        lab = np.where(rng.random((H, W)) < rng.uniform(0, 0.5), rng.integers(2, 10, (H, W)),
                       rng.integers(0, 2, (H, W))).astype(np.uint8)
        fs = sweep_frame(p, lab, ts)
        ref = _sweep_whole_frame(p, np.minimum(lab, 2), ts)
        assert np.array_equal(fs.sizes, ref[0]) and fs.sizes.dtype == np.int64, k
        for i in range(len(ts)):
            area, ov, pr = fs.area[i], fs.overlap[i], fs.pairs[i]
            assert area.dtype == ov.dtype == pr.dtype == np.int64 and pr.shape[1:] == (3,)
            assert sorted(area.tolist()) == ref[1 + 3 * i], (k, i)
            assert sorted(ov.tolist()) == ref[2 + 3 * i], (k, i)
            assert sorted((int(a), int(area[c]), int(n)) for a, c, n in pr) == \
                ref[3 + 3 * i], (k, i)
        # classes_at keeps the components of at least min_pixels, as a whole-frame
        # labelling does, and leaves its inputs alone.
        from scipy.ndimage import label as cc

        road = rng.random((H, W)) < 0.5
        for t, m in ((0.3, 1), (0.3, 4), (0.6, 2), (0.95, 50)):
            before = p.copy()
            got = classes_at(p, road, OperatingPoint(t, m))
            comp, _ = cc(p >= t, structure=[[0, 1, 0], [1, 1, 1], [0, 1, 0]])
            area = np.bincount(comp.ravel())
            want = np.where((comp > 0) & (area[comp] >= m), 2, road.astype(np.uint8))
            assert np.array_equal(got, want) and np.array_equal(p, before), (k, t, m)


def test_sweep_counts_detections_and_false_components():
    lab = np.ones((40, 40), np.uint8)
    lab[5:8, 5:8] = 2  # instance of 9 px
    lab[30:32, 30:32] = 2  # 4 px
    p = np.zeros((40, 40), np.float32)
    p[4:9, 4:9] = 0.8  # a 25 px blob on the first: 9 / 25 on obstacle
    p[20:22, 5:7] = 0.6  # a false 4 px blob
    p[:, 35:] = 0.3  # a strip through nothing
    fs = sweep_frame(p, lab, (0.2, 0.5, 0.7))
    rows = {(r["threshold"], r["min_pixels"]): r for r in sweep_table([fs], (1, 5))}
    assert rows[(0.5, 1)]["idr"] == 0.5 and rows[(0.5, 1)]["false_per_frame"] == 1
    assert rows[(0.5, 5)]["false_per_frame"] == 0  # the 4 px blob is dropped
    assert rows[(0.7, 1)]["false_per_frame"] == 0
    assert rows[(0.2, 1)]["false_per_frame"] == 2  # the strip counts too
    pt = choose_point(list(rows.values()), budget=0.5)
    assert pt.val_idr == 0.5 and pt.val_false_per_frame == 0
    # A blob mostly off the obstacle is no detection: 9 px of 900 (1 %).
    wide = np.zeros((40, 40), np.float32)
    wide[:30, :30] = 0.9
    r = sweep_table([sweep_frame(wide, lab, (0.5,))], (1,))[0]
    assert r["idr"] == 0 and r["false_per_frame"] == 1


@pytest.fixture(scope="module")
def val():
    return build_set(load_split(samples_root(), "val"), "rgb", factor=4, full_labels=True)


def _textbook(val):
    """Logits that mark the labelled obstacles and road at network resolution."""
    out = []
    for y in val.y:
        p = np.where(y == 2, 0.9, 0.02).astype(np.float32)
        out.append(_logits(p, y >= 1))
    return np.stack(out)


def _all_obstacle(val):
    return np.stack([_logits(np.full(y.shape, 0.9, np.float32), y >= 1) for y in val.y])


def _top_of_road(val):
    """Obstacle on the top 2 rows of the road: the far end, where small obstacles are."""
    out = []
    for y in val.y:
        p = np.full(y.shape, 0.02, np.float32)
        rows = np.flatnonzero((y >= 1).any(1) & (y == 1).any(1))
        if len(rows):
            band = np.zeros(y.shape, bool)
            band[rows[0]:rows[0] + 2] = True
            p[band & (y >= 1)] = 0.9
        out.append(_logits(p, y >= 1))
    return np.stack(out)


def _specks(val, seed=0):
    rng = np.random.default_rng(seed)
    out = []
    for y in val.y:
        p = np.where(rng.random(y.shape) < 0.01, rng.random(y.shape), 0.0).astype(np.float32)
        out.append(_logits(p, y >= 1))
    return np.stack(out)


def test_no_degenerate_predictor_wins_selection(val):
    """Selection scores IDR at the operating point chosen on validation: a textbook
    predictor must beat painting everything obstacle, painting the far end of the road
    and scattering specks."""
    score = {name: validate_at_point(None, val, logits=f(val))["idr"]
             for name, f in (("textbook", _textbook), ("all obstacle", _all_obstacle),
                             ("top of road", _top_of_road), ("specks", _specks))}
    assert score["textbook"] > 0.9, score
    for name in ("all obstacle", "top of road", "specks"):
        assert score[name] < 0.5 * score["textbook"], score


def test_the_point_scores_validation_as_test_is_scored(val):
    z = _textbook(val)
    r = validate_at_point(None, val, logits=z)
    point = OperatingPoint.from_dict(r["operating_point"])
    again = PointScore(point)
    for lg, lab in zip(z, val.labels, strict=True):
        again.add(lg, lab)
    res = again.result()
    for k in ("idr", "false_per_frame", "ifdr", "pdr", "miou"):
        assert res[k] == pytest.approx(r[k]), k
    assert r["false_per_frame"] <= point.budget
    with pytest.raises(ValueError, match="full-resolution labels"):
        validate_at_point(None, build_set(load_split(samples_root(), "val"), "rgb"),
                          logits=z)


def test_the_budget_and_instances_that_count(val):
    # The textbook predictor with faint specks (p <= 0.3) scattered over it: a loose
    # budget keeps a low threshold and the specks, a tight one a threshold above them.
    rng = np.random.default_rng(1)
    z = _textbook(val)
    speck = rng.random(z[:, 2].shape) < 0.005
    z[:, 2] = np.where(speck & (z[:, 2] < 0), np.log(0.3 / 0.7 * (np.exp(2) + np.exp(-2))),
                       z[:, 2])
    ps = PointScore()
    for lg, lab in zip(z, val.labels, strict=True):
        ps.add(lg, lab)
    rows = ps.table()
    assert max(r["false_per_frame"] for r in rows) > 5  # the specks are there
    for budget in (0.25, 1.0, 4.0):
        pt = choose_point(rows, budget)
        ok = [r for r in rows if r["false_per_frame"] <= budget]
        assert pt.val_false_per_frame <= budget
        assert pt.val_idr == max(r["idr"] for r in ok)  # the best within the budget
        r = validate_at_point(None, val, logits=z, budget=budget)
        assert r["false_per_frame"] <= budget and r["idr"] == pt.val_idr
    from smallobs_lite.data.labels import obstacle_instances

    y = _textbook(val)
    counts = [obstacle_instances(lab == 2)[1] for lab in val.labels]
    try:
        val.instance_select = [np.arange(n) == 0 for n in counts]  # the first of each frame
        first = validate_at_point(None, val, logits=y)
        assert first["instances"] == sum(1 for n in counts if n)
        val.instance_select = [np.ones(n + 1, bool) for n in counts]
        with pytest.raises(ValueError, match="instances"):
            validate_at_point(None, val, logits=y)
    finally:
        val.instance_select = None


def test_predict_decides_at_the_point_like_classes_of():
    import torch

    from smallobs_lite.segmenter.model import CompactSegmenter
    from smallobs_lite.segmenter.train import predict, predict_logits

    torch.manual_seed(0)
    net = CompactSegmenter(in_channels=4)
    x = np.random.default_rng(0).random((2, 4, 48, 96), dtype=np.float32)
    point = OperatingPoint(0.3, 4)
    got = predict(net, x, point=point, size=(96, 192))
    assert got.shape == (2, 96, 192) and got.dtype == np.uint8
    z = predict_logits(net, x)
    for g, zi in zip(got, z, strict=True):
        assert np.array_equal(g, classes_of(zi, (96, 192), point))
    assert predict(net, x).shape == (2, 48, 96)  # arg-max at the network's resolution
    with pytest.raises(ValueError, match="size"):
        predict(net, x, point=point)
