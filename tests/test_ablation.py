"""The ablation path end to end (reduced: one seed, a few iterations, the sample data), and
the pieces it adds: map options, crops, the selection score."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from smallobs_lite.ablation import (
    CONFIGS,
    TABLES,
    AblationSettings,
    format_tables,
    row_interval,
    run_ablation,
    seed_std,
)
from smallobs_lite.data import load_sequence, load_split
from smallobs_lite.data.paths import samples_root
from smallobs_lite.params import RefineParams, TrainParams
from smallobs_lite.pipeline import Pipeline
from smallobs_lite.segmenter.train import CropSampler, selection_score


def test_selection_score_needs_both_detections_and_few_false_ones():
    assert selection_score({"idr": 1.0, "ifdr": 1.0}, "f1") == 0.0  # paints everything
    assert selection_score({"idr": 1.0, "ifdr": 1.0}, "idr") == 1.0
    assert selection_score({"idr": 0.5, "ifdr": 0.5}, "f1") == pytest.approx(0.5)
    assert selection_score({"idr": 0.5, "iou": {"obstacle": 0.5}}, "idr_iou") == \
        pytest.approx(0.5)
    assert selection_score({"idr": 0.5, "iou": {"obstacle": 0.1}}) == 0.5  # at the point
    assert selection_score({"idr": float("nan"), "ifdr": 0.0}) == 0.0
    with pytest.raises(ValueError, match="select"):
        selection_score({}, "miou")


def test_an_all_obstacle_or_all_road_predictor_loses_selection():
    """On the sample validation labels, at the arg-max: painting every pixel obstacle
    scores IDR 1 and iFDR 0 (one blob is one "true" component), so it wins "f1" and
    "idr"; "idr_iou" ranks a plausible prediction (the obstacles half found, a few false
    pixels) above both trivial ones. (The default criterion, at the operating point, is
    tested with the same predictors in test_operating_point.py.)"""
    from scipy.ndimage import binary_erosion

    from smallobs_lite.data.labels import to_three_classes
    from smallobs_lite.evaluation.segmentation import SegmentationMetrics

    seq = load_sequence(load_split(samples_root(), "val")[0])
    labels = [to_three_classes(seq.read_frame(k).label) for k in seq.indices]
    preds = {"all obstacle": [np.full_like(y, 2) for y in labels],
             "all road": [np.full_like(y, 1) for y in labels]}
    plausible = []
    rng = np.random.default_rng(0)
    for y in labels:
        p = np.where(y == 2, 1, y).astype(np.uint8)
        core = binary_erosion(y == 2, iterations=1)  # the obstacles' cores, edges missed
        p[core] = 2
        p[rng.random(y.shape) < 2e-4] = 2  # scattered false pixels
        plausible.append(p)
    preds["plausible"] = plausible
    scores = {}
    for name, ps in preds.items():
        m = SegmentationMetrics()
        for p, y in zip(ps, labels, strict=True):
            m.add(p, y)
        scores[name] = m.result()
    assert scores["all obstacle"]["idr"] == 1.0 and scores["all obstacle"]["ifdr"] == 0.0
    assert selection_score(scores["all obstacle"], "f1") == 1.0  # gameable, as documented
    best = max(scores, key=lambda n: selection_score(scores[n], "idr_iou"))
    assert best == "plausible", {n: selection_score(r, "idr_iou") for n, r in scores.items()}
    assert selection_score(scores["all road"], "idr_iou") == 0.0
    assert selection_score(scores["all obstacle"], "idr_iou") < 0.05


def test_crop_sampler_centres_the_asked_share_of_crops_on_obstacles():
    y = np.zeros((3, 60, 100), np.int64)
    y[1, 50, 90] = 2
    x = np.arange(3 * 60 * 100, dtype=np.float32).reshape(3, 1, 60, 100)

    def hits(share):
        s = CropSampler(y, (16, 32), seed=0, **({} if share is None else
                                               {"obstacle_share": share}))
        n = 0
        for _ in range(200):
            xb, yb = s.take(x, y, 4)
            assert tuple(xb.shape) == (4, 1, 16, 32) and tuple(yb.shape) == (4, 16, 32)
            n += int((yb == 2).sum())
        return n

    # 1/3 of the crops come from image 1, half of those are centred on its obstacle.
    assert 100 < hits(0.5) < 240
    # The default is uniform crops (the class weights are the one rebalancing): a crop
    # holds the corner pixel with probability about 1/(45 * 69).
    assert hits(None) < 10
    with pytest.raises(ValueError, match="crop"):
        CropSampler(y, (4, 4))


def test_map_extrinsics_and_detector_options():
    seq = load_sequence(load_split(samples_root(), "test")[0])
    fr = seq.read_frame(seq.indices[6])
    true = Pipeline("current")(fr, seq)
    coarse = Pipeline("current", extrinsics="coarse")(fr, seq)
    same = Pipeline("current", extrinsics={seq.name: seq.calibration.T_cam_lidar})(fr, seq)
    np.testing.assert_array_equal(same, true)
    assert true.max() == 1.0 and not np.array_equal(coarse, true)
    none = Pipeline("current", detector=lambda p: np.zeros(len(p), bool))(fr, seq)
    assert none.max() == 0.0
    with pytest.raises(KeyError, match=seq.name):
        Pipeline("current", extrinsics={"other": np.eye(4)})(fr, seq)
    with pytest.raises(ValueError, match="detector: expected a"):
        Pipeline("current", detector=lambda p: np.zeros(3, bool))(fr, seq)


def test_reduced_ablation_end_to_end(tmp_path):
    # Every stage shortened: training, refinement and the Conv-1D baseline.
    s = AblationSettings(seeds=1, calib_frames=2, max_frames=6,
                         base=TrainParams(iters=4, eval_every=2, batch=2, crop=(48, 64)),
                         train=TrainParams(iters=3, eval_every=3, batch=2, crop=(48, 64)),
                         refine=RefineParams(max_iters=40), conv1d_epochs=1,
                         conv1d_sequences=2)
    rec = run_ablation(samples_root(), s, out=tmp_path, progress=False)
    assert set(rec["results"]) == set(CONFIGS)
    # 2 test sequences x 6 frames, all scored: the rig's extrinsics were refined once, on
    # 2 frames of the training sequence (pooled), with no test label
    assert rec["test_frames_scored"] == 12
    for name, r in rec["results"].items():
        assert len(r["runs"]) == 1
        for k in ("idr", "pdr", "miou"):
            v = r[k]["mean"]
            assert np.isnan(v) or 0.0 <= v <= 1.0, (name, k, v)
        assert 0.0 <= r["ifdr"]["mean"] <= 1.0
    ext = rec["extrinsics"]
    assert len(ext) == 4
    assert {n: len(e["frames"]) for n, e in ext.items()} == {
        "syn_train_curb": 2, "syn_val_flat": 0, "syn_test_curb": 0, "syn_test_flat": 0}
    Ts = [np.asarray(e["T"]) for e in ext.values()]
    assert all(np.array_equal(T, Ts[0]) for T in Ts)  # one rig, one refinement
    pooled = ext["syn_test_curb"]["pooled"]
    assert pooled["frames"] == 2 and pooled["sequences"] == ["syn_train_curb"]
    assert len(pooled["axis_error_after"]) == 6
    on_disk = json.loads((tmp_path / "ablation.json").read_text())
    assert on_disk["settings"]["seeds"] == 1
    # The parameters of every stage are saved, per row: Table 6's σ 7 rows say 7.
    assert on_disk["settings"]["train"]["iters"] == 3
    assert on_disk["settings"]["refine"]["max_iters"] == 40
    assert on_disk["results"]["cm/coarse-s7"]["params"]["confidence"]["sigma"] == 7.0
    assert on_disk["results"]["rgb+cm"]["params"]["confidence"]["sigma"] == 5.0
    # Per instance: physical obstacle, coverage by the LiDAR map, detections per run
    inst = on_disk["instances"]
    assert inst and all(i["key"][0].startswith("syn_test") for i in inst)
    assert {i["covered"] for i in inst} <= {True, False}
    for r in on_disk["results"].values():
        assert len(r["runs"][0]["instance_detected"]) == len(inst)
    est, lo, hi = row_interval(on_disk, "rgb+cm")
    assert lo <= est <= hi
    d = row_interval(on_disk, "rgb+cm", minus="rgb+cm")
    assert d == (0.0, 0.0, 0.0)  # a row minus itself: exactly nothing, every resample
    # Every run is scored at the operating point its validation chose, and keeps its curve
    for r in on_disk["results"].values():
        run = r["runs"][0]
        pt = run["operating_point"]
        assert 0 < pt["threshold"] < 1 and pt["min_pixels"] >= 1
        assert run["curve"] and all(set(c) == {"threshold", "false_per_frame", "idr"}
                                    for c in run["curve"])
        assert {"idr_beyond", "idr_camouflaged", "argmax", "detected_at"} <= set(run)
        assert len(run["idr_by_band"]) == 8  # 0-80 m
    assert all("in_range" in i and "camouflaged" in i for i in inst)
    md = (tmp_path / "ablation.md").read_text()
    assert "## IDR with 95 % intervals (seeds and physical obstacles)" in md
    assert "| rgb+cm |" in md and "Paired difference to the Image row" in md
    assert "## The curves: IDR within a false-component budget" in md
    assert "## Operating points (chosen on validation" in md
    assert "## The same networks at their arg-max" in md
    assert "## Extrinsics of the rig" in md and "every test frame scored" in md
    for title, rows in TABLES.items():
        assert f"## {title}" in md
        for label, _ in rows:
            assert f"| {label} |" in md
    assert md == format_tables(on_disk)
    # Reference checkpoints of Table 1's rows: they load and rebuild their own inputs.
    from smallobs_lite.segmenter.model import load_checkpoint
    from smallobs_lite.segmenter.runs import inputs_of

    for name, channels in (("rgb", 3), ("rgb+cm", 4), ("rgb+cm+tp", 4)):
        model, cfg = load_checkpoint(tmp_path / "checkpoints" / f"{name}.pt", channels)
        curve = json.loads((tmp_path / "checkpoints" / f"{name}.curves.json").read_text())
        assert len(curve["loss"]) == 3 and curve["val"][-1][0] == 3
        assert cfg["ablation_config"] == name and cfg["train"]["iters"] == 3
        assert cfg["base_train"]["iters"] == 4 and len(curve["base"]["loss"]) == 4
    kw = inputs_of(cfg)
    assert set(kw["extrinsics"]) == set(ext)  # one refined T per sequence, as refined
    for seq_name, e in ext.items():
        np.testing.assert_allclose(kw["extrinsics"][seq_name], e["T"], atol=1e-8)
    assert not (tmp_path / "checkpoints" / "cm").exists()  # only Table 1's rows


def test_ablation_bad_inputs(tmp_path):
    with pytest.raises(ValueError, match="unknown"):
        run_ablation(samples_root(), AblationSettings(configs=("rgb", "rgb+depth")))
    with pytest.raises(ValueError, match="--seeds"):
        run_ablation(samples_root(), AblationSettings(seeds=0))
    with pytest.raises(ValueError, match="--calibration"):
        run_ablation(samples_root(), AblationSettings(calibration="each"))
    with pytest.raises(ValueError, match="--calib-frames"):
        run_ablation(samples_root(), AblationSettings(calib_frames=0))
    (tmp_path / "train").mkdir()
    with pytest.raises(FileNotFoundError, match="no sequence folders"):
        run_ablation(tmp_path, AblationSettings(seeds=1))


def test_calibration_frames_of_a_run(tmp_path):
    """The frames that refined a run's extrinsics are named by its configuration (or, for
    a reference checkpoint made before, by the ablation.json beside it); without either,
    scoring it would leak labels, so it is refused."""
    from smallobs_lite.segmenter.runs import calibration_frames

    assert calibration_frames({"extrinsics": "calib"}) == {}
    cfg = {"extrinsics": "refined", "calibration_frames": {"a": [0, 2]}}
    assert calibration_frames(cfg) == {"a": [0, 2]}
    ck = tmp_path / "results" / "checkpoints" / "rgb+cm.pt"
    ck.parent.mkdir(parents=True)
    with pytest.raises(ValueError, match="cannot be scored without leaking labels"):
        calibration_frames({"extrinsics": "refined"}, ck)
    (tmp_path / "results" / "ablation.json").write_text(json.dumps(
        {"extrinsics": {"b": {"frames": [4, 6]}}}))
    assert calibration_frames({"extrinsics": "refined"}, ck) == {"b": [4, 6]}


def test_bad_checkpoint_configurations_are_refused():
    with pytest.raises(ValueError, match=r"checkpoints: \['cm/ransac'\]"):
        run_ablation(samples_root(), AblationSettings(checkpoints=("cm/ransac",)),
                     progress=False)


def test_pooled_calibration_needs_one_rig_and_per_sequence_skips_its_frames():
    """Pooling refuses sequences of different rigs (naming the field); the per-sequence
    protocol refines each on its own first frames and names them (never scored)."""
    from smallobs_lite.ablation import refine_pooled_extrinsics, refine_split_extrinsics
    from smallobs_lite.data import load_sequence, load_split

    seqs = [load_sequence(p) for p in load_split(samples_root(), "test")]
    other = load_sequence(seqs[1].path)
    other.calibration = other.calibration.with_extrinsics(
        seqs[1].calibration.T_cam_lidar)  # same K ...
    other.calibration.T_cam_lidar_coarse = np.eye(4)  # ... another coarse calibration
    with pytest.raises(ValueError, match="differ in T_cam_lidar_coarse: they are not one rig"):
        refine_pooled_extrinsics([seqs[0]], [seqs[0], other], calib_frames=1,
                                 refine=RefineParams(max_iters=10))
    per = refine_split_extrinsics(seqs, calib_frames=2, refine=RefineParams(max_iters=10))
    assert {n: e["frames"] for n, e in per.items()} == {s.name: s.indices[:2] for s in seqs}


def test_the_committed_record_regenerates_its_tables():
    """results/ablation.md is results/ablation.json formatted: the same text on every
    machine (no computation; the record's numbers are the machine's that made it)."""
    from smallobs_lite.data.paths import REPO_ROOT

    record = json.loads((REPO_ROOT / "results" / "ablation.json").read_text())
    assert format_tables(record) == (REPO_ROOT / "results" / "ablation.md").read_text()


def test_the_tables_spread_is_the_sample_std_over_seeds():
    """The ± beside a mean is the sample standard deviation over seeds (n - 1), read from
    the stored per-seed values; a row of one seed shows none (it has no spread)."""
    from smallobs_lite.data.paths import REPO_ROOT

    assert seed_std([0.1, 0.3]) == pytest.approx(np.sqrt(0.02))
    assert seed_std([0.1, np.nan, 0.3]) == pytest.approx(np.sqrt(0.02))
    assert np.isnan(seed_std([0.4])) and np.isnan(seed_std([]))
    record = json.loads((REPO_ROOT / "results" / "ablation.json").read_text())
    idr = record["results"]["rgb+cm"]["idr"]
    sd = np.std(idr["values"], ddof=1)
    assert len(idr["values"]) == 5 and sd > np.std(idr["values"]) * 1.1
    assert f"| Image + CM | {idr['mean']:.3f} ± {sd:.3f} |" in format_tables(record)
    one = record["results"]["cm/ransac"]
    assert len(one["runs"]) == 1
    argmax = format_tables(record).split("arg-max (the earlier protocol)")[1]
    row = next(line for line in argmax.splitlines() if line.startswith("| cm/ransac |"))
    assert "±" not in row
    assert "Mean ± sample std (n − 1) over 5 seeds" in format_tables(record)
    # A record made before the per-seed values were stored prints what it stored, and
    # says which std that is.
    for e in record["results"].values():
        for v in e.values():
            if isinstance(v, dict):
                v.pop("values", None)
    legacy = format_tables(record)
    assert "Mean ± std (as recorded: population, n)" in legacy
    assert f"| Image + CM | {idr['mean']:.3f} ± {idr['std']:.3f} |" in legacy


def test_operating_points_are_chosen_without_test_labels(tmp_path):
    """The same run on a copy of the data whose test labels say something else: every
    operating point and every validation score stays the same (only the test scores
    move), so no test label chose a threshold, a minimum size or an iterate."""
    import shutil

    import cv2

    data = tmp_path / "data"
    shutil.copytree(samples_root(), data)
    for lab in (data / "test").rglob("labels/*.png"):
        img = cv2.imread(str(lab), cv2.IMREAD_UNCHANGED)
        cv2.imwrite(str(lab), np.where(img >= 2, 1, img).astype(np.uint8))  # no obstacle
    s = AblationSettings(seeds=1, calib_frames=2, max_frames=6, configs=("rgb", "rgb+cm"),
                         base=TrainParams(iters=4, eval_every=2, batch=2, crop=(48, 64)),
                         train=TrainParams(iters=4, eval_every=2, batch=2, crop=(48, 64)),
                         refine=RefineParams(max_iters=40), checkpoints=())
    a = run_ablation(samples_root(), s, progress=False)
    b = run_ablation(data, s, progress=False)
    for c in s.configs:
        ra, rb = a["results"][c]["runs"][0], b["results"][c]["runs"][0]
        assert ra["operating_point"] == rb["operating_point"]
        assert ra["best_iteration"] == rb["best_iteration"]
    assert a["instances"] and not b["instances"]  # the test labels did change


def test_paired_differences_take_the_seeds_both_rows_trained():
    """A Table 4 row has 2 seeds where Table 1's have 5: its difference to Image pairs
    the networks of seeds 0 and 1 (it raised a broadcasting error)."""
    rng = np.random.default_rng(0)
    inst = [{"key": ["s", k % 7], "in_range": True, "covered": bool(k % 3 == 0),
             "camouflaged": False} for k in range(40)]

    def runs(n, p):
        return [{"seed": sd, "instance_detected": (rng.random(40) < p).astype(int).tolist()}
                for sd in range(n)]

    record = {"instances": inst, "results": {"rgb": {"runs": runs(5, 0.3)},
                                             "cm/ransac": {"runs": runs(2, 0.6)}}}
    est, lo, hi = row_interval(record, "cm/ransac", minus="rgb")
    a = np.array([r["instance_detected"] for r in record["results"]["cm/ransac"]["runs"]])
    b = np.array([r["instance_detected"] for r in record["results"]["rgb"]["runs"][:2]])
    assert est == pytest.approx((a - b).mean()) and lo <= est <= hi
    # seeds are matched by number, not position
    record["results"]["cm/ransac"]["runs"] = record["results"]["cm/ransac"]["runs"][::-1]
    assert row_interval(record, "cm/ransac", minus="rgb")[0] == pytest.approx(est)
    record["results"]["cm/ransac"]["runs"] = [dict(r, seed=r["seed"] + 10) for r in
                                             record["results"]["cm/ransac"]["runs"]]
    assert np.isnan(row_interval(record, "cm/ransac", minus="rgb")[0])


def test_the_record_command_always_names_its_thread_count():
    """The default count is the machine's, so a record's command must say the count it
    was made with: 2 for the committed record. One made before the field existed trained
    on torch's default count of a machine it does not name: its command names no count
    (none would reproduce it for sure) and its tables say so."""
    from smallobs_lite.ablation.report import _command

    rec = json.loads((Path(__file__).resolve().parents[1] / "results" / "ablation.json")
                     .read_text())
    assert "--threads 2" in _command(rec["settings"])
    assert "thread count was not recorded" not in format_tables(rec)
    legacy = json.loads(json.dumps(rec))
    del legacy["settings"]["train"]["threads"]
    assert "--threads" not in _command(legacy["settings"])
    assert "its torch thread count was not recorded" in format_tables(legacy).split("\n\n")[2]


def test_a_table_mixing_seed_counts_reads_every_row_on_the_shared_seeds():
    """Table 4 holds one-seed rows beside Table 1's five-seed Geometric row: a five-seed
    mean beside seed 0's value would compare seeds, not detectors (in the committed record
    Geometric is 0.266 over five seeds, 0.231 on seed 0, RANSAC 0.220 on seed 0)."""
    from smallobs_lite.data.paths import REPO_ROOT

    record = json.loads((REPO_ROOT / "results" / "ablation.json").read_text())
    res = record["results"]
    seed0 = next(r for r in res["rgb+cm"]["runs"] if r["seed"] == 0)
    table4 = format_tables(record).split("## Table 4")[1].split("## ")[0]
    geo = next(line for line in table4.splitlines() if line.startswith("| Geometric |"))
    assert geo.split(" | ")[1] == f"{seed0['idr']:.3f}"
    assert f"{res['rgb+cm']['idr']['mean']:.3f} ± " not in geo
    assert "± 0.000" not in table4  # one seed has no spread to show
    assert "read on seed 0" in table4 and "over its 5 seeds: IDR " in table4
    # A table whose rows all trained the same seeds keeps its means and spreads.
    table1 = format_tables(record).split("## Table 1")[1].split("## ")[0]
    sd = seed_std(res["rgb+cm"]["idr"]["values"])
    assert f"{res['rgb+cm']['idr']['mean']:.3f} ± {sd:.3f}" in table1


def test_every_configured_detector_is_in_the_table_under_its_own_name():
    """The ablation's detectors are one table (issue: one detector contract): each
    configuration's name is in it, each built detector records the same name, and an
    unknown name is refused by name."""
    from smallobs_lite.ablation.run import DETECTORS, build_detector
    from smallobs_lite.ablation.settings import CONFIGS
    from smallobs_lite.lidar.baselines import Conv1DDetector, RansacDetector

    assert {c.get("detector", "geometric") for c in CONFIGS.values()} <= set(DETECTORS)
    assert {RansacDetector.name, Conv1DDetector.name} == set(DETECTORS) - {"geometric"}
    assert build_detector(None, AblationSettings()) is None
    assert build_detector("ransac", AblationSettings()).name == "ransac"
    with pytest.raises(ValueError, match="detector: unknown 'loam'.*geometric, ransac"):
        build_detector("loam", AblationSettings())
