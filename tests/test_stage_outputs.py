"""Every stage's outputs on the sample frames, against the committed ``stage_outputs.json``:
a refactor that says "no behaviour change" must leave every one of them as it was.

What is recorded, per sample frame and per built-in road method (with and without the
height gate, and with the ground plane refused): the obstacle mask, the
road, the segments (ring, first, last, point count) and the breakpoint signs as digests
(discrete: identical on every CPU), the ground plane and the confidence map's sum
(floats: within 1e-9 and 1e-6 relative); per sequence, the propagated maps' sums for both
temporal kinds; per reference checkpoint, the classes it predicts at its operating point
on the sample test frames (within 0.05 % of a frame's pixels: a probability on the
threshold may flip with the CPU's arithmetic, ``segmenter.train.predict``) and its logits'
sum; the extrinsics refinement from the coarse start (its T within 1e-7).

A change that is meant to change outputs rewrites the file in the same commit
(``python tests/test_stage_outputs.py --write``), so that its diff shows what moved.
"""

from __future__ import annotations

import hashlib
import json
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

OUTPUTS = Path(__file__).with_name("stage_outputs.json")
ROADS = ("auto", "curbs", "ground", "labels", "none")
#: Entry name -> LidarParams fields: each road method with and without the height gate
#: (no gate: a plane only where the method needs one), and a refused plane (a sensor
#: height no scan has: "ground" and "auto" then find no road).
VARIANTS = [(road, {"road": road}) for road in ROADS] + [
    (f"{road}/no-gate", {"road": road, "max_height": None}) for road in ROADS] + [
    ("auto/refused-plane", {"road": "auto", "sensor_height": (10.0, 11.0)})]
CHECKPOINTS = ("rgb", "rgb+cm", "rgb+cm+tp")


def _digest(*arrays) -> str:
    h = hashlib.sha256()
    for a in arrays:
        a = np.ascontiguousarray(a)
        h.update(f"{a.dtype}{a.shape}".encode())
        h.update(a.tobytes())
    return h.hexdigest()[:20]


def lidar_outputs() -> dict:
    import smallobs_lite as sol
    from smallobs_lite.data import load_sequence, load_split
    from smallobs_lite.data.paths import samples_root
    from smallobs_lite.lidar.baselines import ransac_obstacles

    out = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the samples' diagnostics are not what is checked
        for split in ("train", "val", "test"):
            for path in load_split(samples_root(), split):
                seq = load_sequence(path)
                for k in seq.indices:
                    fr = seq.read_frame(k)
                    for key, lidar in VARIANTS:
                        prm = sol.MethodParams(lidar=sol.LidarParams(**lidar))
                        r = sol.run_frame(fr, seq.calibration, prm, label=fr.label)
                        s = r.segments
                        out[f"{seq.name}/{k}/{key}"] = {
                            "mask": _digest(r.obstacle_mask), "road": _digest(r.road),
                            "segments": _digest(s.ring, s.first, s.last, s.n_points, s.G),
                            "plane": None if r.plane is None else [float(v) for v in r.plane],
                            "cmap_sum": float(r.cmap.sum(dtype=np.float64))}
                    out[f"{seq.name}/{k}/ransac"] = {"mask": _digest(ransac_obstacles(fr.points))}
                for kind in ("forward", "aggregation"):
                    pipe = sol.Pipeline(kind)
                    out[f"{seq.name}/{kind}"] = {"map_sums": [
                        float(pipe(seq.read_frame(k), seq).sum(dtype=np.float64))
                        for k in seq.indices]}
    return out


def checkpoint_outputs() -> dict:
    from smallobs_lite.data import load_sequence, load_split
    from smallobs_lite.data.paths import samples_root
    from smallobs_lite.segmenter.model import load_checkpoint
    from smallobs_lite.segmenter.runs import (
        checkpoint_threads,
        operating_point,
        rebuild_inputs,
        reference_checkpoint,
    )
    from smallobs_lite.segmenter.train import predict, predict_logits

    out = {}
    test = [load_sequence(p) for p in load_split(samples_root(), "test")]
    for name in CHECKPOINTS:
        model, cfg = load_checkpoint(reference_checkpoint(name))
        data = rebuild_inputs(test, cfg, own_calibration=True)
        threads = checkpoint_threads(cfg)
        size = test[0].calibration.height, test[0].calibration.width
        classes = predict(model, data.x, threads=threads, point=operating_point(cfg),
                          size=size)
        logits = predict_logits(model, data.x, threads=threads)
        out[name] = {"class_counts": [np.bincount(c.ravel(), minlength=3).tolist()
                                      for c in classes],
                     "logit_sum": float(logits.sum(dtype=np.float64))}
    return out


def refinement_outputs() -> dict:
    """The extrinsics refinement from the coarse start on the first test sequence: default
    objective and the paper's loss alone, detector-selected samples, 40 iterations."""
    from smallobs_lite.data.paths import sample_sequence
    from smallobs_lite.extrinsics.refine import make_samples, refine_extrinsics

    seq = sample_sequence("test", 0)
    c = seq.calibration
    out = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        samples = make_samples(seq, select="detector", T_init=c.T_cam_lidar_coarse)
        for name, kw in {"default": {}, "paper": {"edge": 0.0, "centre": 0.0, "slack": 0.0,
                                                 "loss": "hard"}}.items():
            r = refine_extrinsics(samples, c, c.T_cam_lidar_coarse, max_iters=40, **kw)
            out[name] = {"T": np.asarray(r.T).tolist(), "final_loss": float(r.final_loss),
                         "iterations": int(r.iterations)}
    return out


def _committed() -> dict:
    return json.loads(OUTPUTS.read_text())


def test_lidar_stage_outputs_are_the_committed_ones():
    want, got = _committed()["lidar"], lidar_outputs()
    assert set(got) == set(want)
    bad = []
    for key, w in want.items():
        g = got[key]
        for field in ("mask", "road", "segments"):
            if field in w and g[field] != w[field]:
                bad.append(f"{key} {field}")
        if "plane" in w and (w["plane"] is None) != (g["plane"] is None) or (
                w.get("plane") is not None and not np.allclose(g["plane"], w["plane"],
                                                               rtol=0, atol=1e-9)):
            bad.append(f"{key} plane {g['plane']} != {w['plane']}")
        if "cmap_sum" in w and g["cmap_sum"] != pytest.approx(w["cmap_sum"], rel=1e-6):
            bad.append(f"{key} cmap_sum {g['cmap_sum']} != {w['cmap_sum']}")
        if "map_sums" in w and g["map_sums"] != pytest.approx(w["map_sums"], rel=1e-6,
                                                              abs=1e-6):
            bad.append(f"{key} map_sums")
    assert not bad, f"{len(bad)} outputs changed: {bad[:10]}"


def test_reference_checkpoints_predict_the_committed_classes():
    want, got = _committed()["checkpoints"], checkpoint_outputs()
    assert set(got) == set(want) == set(CHECKPOINTS)
    for name in CHECKPOINTS:
        g, w = np.array(got[name]["class_counts"]), np.array(want[name]["class_counts"])
        assert g.shape == w.shape, name
        pixels = w.sum(axis=1, keepdims=True)
        assert (np.abs(g - w) <= 5e-4 * pixels).all(), (name, np.abs(g - w).max())
        assert got[name]["logit_sum"] == pytest.approx(want[name]["logit_sum"], rel=1e-5)


def test_the_refinement_reaches_the_committed_extrinsics():
    """Bound: 1e-7 in each entry of T (rotation entries, and metres), far below the
    refinement's 2 cm / 0.1 deg targets; the same iterations."""
    want, got = _committed()["refinement"], refinement_outputs()
    assert set(got) == set(want)
    for name in want:
        np.testing.assert_allclose(got[name]["T"], want[name]["T"], rtol=0, atol=1e-7,
                                   err_msg=name)
        assert got[name]["final_loss"] == pytest.approx(want[name]["final_loss"], rel=1e-6)
        assert got[name]["iterations"] == want[name]["iterations"]


def main(argv: list[str]) -> int:
    if argv != ["--write"]:
        print("usage: python tests/test_stage_outputs.py --write   (rewrites "
              f"{OUTPUTS.name} from this code)", file=sys.stderr)
        return 2
    data = {"lidar": lidar_outputs(), "checkpoints": checkpoint_outputs(),
            "refinement": refinement_outputs()}
    tmp = OUTPUTS.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(data, indent=0, sort_keys=True) + "\n")
    tmp.replace(OUTPUTS)
    print(f"wrote {OUTPUTS} ({len(data['lidar'])} LiDAR entries, "
          f"{len(data['checkpoints'])} checkpoints)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
