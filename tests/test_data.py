"""Data model: calib.json, load_sequence/load_split and every bad input they must name."""

from __future__ import annotations

import json
import warnings

import cv2
import numpy as np
import pytest

from smallobs_lite.data import (
    SOD_PUBLISHED_K,
    Calibration,
    Frame,
    check_points,
    load_sequence,
    load_split,
    write_frame,
)
from smallobs_lite.geometry import so3_exp

from .conftest import small_calibration


def test_calibration_round_trip(tmp_path):
    cal = small_calibration()
    cal.distortion = None
    T = cal.T_cam_lidar.copy()
    T[:3, :3] = T[:3, :3] @ so3_exp([0.01, -0.02, 0.005])
    cal2 = Calibration(K=cal.K, T_cam_lidar=cal.T_cam_lidar, width=64, height=48,
                       distortion=[0.1, -0.01, 0.001, 0.002, 0.0], T_cam_lidar_coarse=T,
                       source="round trip")
    path = cal2.save(tmp_path / "calib.json")
    back = Calibration.load(path)
    np.testing.assert_array_equal(back.K, cal2.K)
    np.testing.assert_array_equal(back.T_cam_lidar, cal2.T_cam_lidar)
    np.testing.assert_array_equal(back.T_cam_lidar_coarse, T)
    np.testing.assert_array_equal(back.distortion, [0.1, -0.01, 0.001, 0.002, 0.0])
    assert (back.width, back.height, back.source) == (64, 48, "round trip")
    assert json.loads(path.read_text())["format"] == "smallobs_lite.calib/1"
    assert not list(tmp_path.glob(".*tmp"))  # no temporary file left behind


@pytest.mark.parametrize(
    "change, message",
    [
        ({"K": [[1, 0], [0, 1]]}, "field 'K' must have shape"),
        ({"K": [[-5, 0, 1], [0, 5, 1], [0, 0, 1]]}, "positive focal"),
        ({"width": 0}, "field 'width'"),
        ({"height": 12.5}, "field 'height'"),
        ({"distortion": [0.1, 0.2, 0.3]}, "field 'distortion'"),
        ({"T_cam_lidar": np.diag([1.2, 1, 1, 1]).tolist()}, "T_cam_lidar.*not a rigid"),
        ({"T_cam_lidar_coarse": np.diag([1, 1, -1, 1]).tolist()}, "T_cam_lidar_coarse"),
        ({"T_cam_lidar": [[0, 0, 0, "a"]] * 4}, "field 'T_cam_lidar' is not a numeric"),
        ({"colour": 3}, "unknown field"),
        ({"format": "other/2"}, "field 'format'"),
    ],
)
def test_calibration_bad_fields_are_named(tmp_path, change, message):
    d = small_calibration().to_dict()
    d.update(change)
    p = tmp_path / "calib.json"
    p.write_text(json.dumps(d))
    with pytest.raises(ValueError, match=message) as exc:
        Calibration.load(p)
    assert str(p) in str(exc.value)


def test_calibration_missing_field_and_bad_json(tmp_path):
    p = tmp_path / "calib.json"
    d = small_calibration().to_dict()
    del d["K"]
    p.write_text(json.dumps(d))
    with pytest.raises(ValueError, match="missing field.*'K'"):
        Calibration.load(p)
    p.write_text("{not json")
    with pytest.raises(ValueError, match="not valid JSON"):
        Calibration.load(p)
    with pytest.raises(FileNotFoundError, match="nope.json"):
        Calibration.load(tmp_path / "nope.json")


def test_load_sequence_reads_frames(make_sequence):
    path = make_sequence(frames=4, labelled=(1, 3))
    seq = load_sequence(path)
    assert len(seq) == 4 and seq.name == "seq_a" and seq.num_labelled == 2
    f = seq[1]
    assert isinstance(f, Frame) and f.index == 1
    assert f.image.shape == (48, 64, 3) and f.image.dtype == np.uint8
    assert f.label.shape == (48, 64) and f.label.dtype == np.uint8
    assert f.points.shape == (200, 5) and f.points.dtype == np.float32
    assert seq[0].label is None
    np.testing.assert_allclose(f.pose[:3, 3], [1.0, 0.5, 0.0])
    assert [fr.index for fr in seq] == [0, 1, 2, 3]
    assert [fr.index for fr in seq[1:4:2]] == [1, 3]
    assert seq[-1].index == 3
    with pytest.raises(IndexError):
        seq[4]
    with pytest.raises(TypeError):
        seq["a"]
    # the label alone: the same array, None where there is none, and no image read
    assert np.array_equal(seq.read_label(1), f.label) and seq.read_label(0) is None
    label3 = seq[3].label
    (path / "image" / "0000000003.png").unlink()
    assert np.array_equal(seq.read_label(3), label3)
    with pytest.raises(FileNotFoundError, match="0000000003.png"):
        seq[3]


def test_rgba_and_jpeg_images(make_sequence):
    path = make_sequence(frames=2, labelled=())
    rgb = load_sequence(path)[0].image
    bgra = cv2.cvtColor(rgb, cv2.COLOR_RGB2BGRA)
    cv2.imwrite(str(path / "image" / "0000000000.png"), bgra)
    np.testing.assert_array_equal(load_sequence(path)[0].image, rgb)
    (path / "image" / "0000000001.png").unlink()
    cv2.imwrite(str(path / "image" / "0000000001.jpg"), np.full((48, 64, 3), 200, np.uint8))
    img = load_sequence(path)[1].image
    assert img.shape == (48, 64, 3) and abs(int(img.mean()) - 200) <= 1


def test_odometry_offset_detected(make_sequence):
    path = make_sequence(name="loam", frames=3, labelled=(), odometry_start=1)
    seq = load_sequence(path)
    assert seq.odometry_offset == 1
    np.testing.assert_allclose(seq[0].pose[:3, 3], [0.0, 0.0, 0.0])
    np.testing.assert_allclose(seq[2].pose[:3, 3], [2.0, 1.0, 0.0])
    shifted = load_sequence(path, odometry_offset=0)
    assert shifted[0].pose is None  # no odometry file 0000000000.npy
    assert shifted[2].pose[0, 3] == pytest.approx(1.0)  # the pose of scan 1: off by one


def test_missing_calib_falls_back_with_warning(make_sequence):
    path = make_sequence(frames=1, labelled=(), with_calib=False)
    with pytest.warns(UserWarning, match="no calib.json.*published intrinsics"):
        seq = load_sequence(path)
    np.testing.assert_array_equal(seq.calibration.K, SOD_PUBLISHED_K)
    with pytest.raises(ValueError, match="differs from the calibration's 1280x720"):
        seq[0]


def test_bad_inputs_name_the_file(make_sequence, tmp_path):
    path = make_sequence(frames=3, labelled=(0,))
    # Truncated .npy
    scan = path / "velodyne" / "0000000001.npy"
    scan.write_bytes(scan.read_bytes()[:300])
    with pytest.raises(ValueError, match="0000000001.npy"):
        load_sequence(path)[1]
    # Wrong shape
    np.save(scan, np.zeros((10, 4), np.float32))
    with pytest.raises(ValueError, match=r"0000000001.npy.*shape \(N, 5\)"):
        load_sequence(path)[1]
    # NaN coordinates: an error by default, dropped on request
    bad = np.ones((10, 5), np.float32)
    bad[3, 1] = np.nan
    bad[5, :3] = 0.0
    np.save(scan, bad)
    with pytest.raises(ValueError, match="NaN/inf.*row 3.*zero range.*row 5"):
        load_sequence(path)[1]
    with pytest.warns(UserWarning, match="dropped"):
        pts = load_sequence(path, invalid_points="drop")[1].points
    assert pts.shape == (8, 5)
    # Non-integer ring
    bad = np.ones((4, 5), np.float32)
    bad[0, 4] = 1.5
    np.save(scan, bad)
    with pytest.raises(ValueError, match="field 'ring'"):
        load_sequence(path)[1]
    # Pickled object array is refused
    np.save(scan, np.array([{"a": 1}], dtype=object), allow_pickle=True)
    with pytest.raises(ValueError, match="0000000001.npy"):
        load_sequence(path)[1]
    # Label of a different size
    cv2.imwrite(str(path / "labels" / "0000000000.png"), np.zeros((10, 10), np.uint8))
    with pytest.raises(ValueError, match="0000000000.png.*label size 10x10 differs"):
        load_sequence(path)[0]
    with pytest.raises(ValueError, match="0000000000.png.*label size 10x10 differs from the "
                       "calibration"):
        load_sequence(path).read_label(0)  # without the image, against the calibration
    # Missing scan file
    (path / "velodyne" / "0000000002.npy").unlink()
    with pytest.raises(FileNotFoundError, match="0000000002.npy"):
        load_sequence(path)
    with pytest.warns(UserWarning, match="left out"):
        assert len(load_sequence(path, skip_incomplete=True)) == 2
    # Missing folders
    with pytest.raises(FileNotFoundError, match="sequence folder not found"):
        load_sequence(tmp_path / "nowhere")
    (tmp_path / "empty" / "image").mkdir(parents=True)
    with pytest.raises(FileNotFoundError, match="missing folder 'velodyne/'"):
        load_sequence(tmp_path / "empty")


def test_corrupt_image_and_bad_odometry(make_sequence):
    path = make_sequence(frames=2, labelled=())
    (path / "image" / "0000000000.png").write_bytes(b"\x89PNG garbage")
    with pytest.raises(ValueError, match="0000000000.png.*not a readable image"):
        load_sequence(path)[0]
    np.save(path / "odometry" / "0000000001.npy", np.zeros(7))
    with pytest.raises(ValueError, match="odometry.*0000000001.npy|0000000001.npy.*norm"):
        load_sequence(path)[1]


def test_check_points_shapes():
    assert check_points(np.zeros((0, 5))).shape == (0, 5)
    with pytest.raises(ValueError, match="scan.bin"):
        check_points(np.zeros((3, 3)), source="scan.bin")
    with pytest.raises(ValueError, match="dtype"):
        check_points(np.array([["a"] * 5]), source="x")


def test_load_split(tmp_path, make_sequence):
    root = tmp_path / "ds"
    for split, name in [("train", "s1"), ("train", "s0"), ("test", "t0")]:
        (root / split).mkdir(parents=True, exist_ok=True)
        make_sequence(name=name, frames=1, labelled=(), root=root / split)
    assert [p.name for p in load_split(root, "train")] == ["s0", "s1"]
    with pytest.raises(FileNotFoundError, match="val"):
        load_split(root, "val")
    with pytest.raises(ValueError, match="split"):
        load_split(root, "validation")


def test_write_frame_validates(tmp_path):
    with pytest.raises(ValueError, match="image"):
        write_frame(tmp_path, 0, np.zeros((4, 4), np.uint8), np.zeros((1, 5), np.float32))
    with pytest.raises(ValueError, match="label"):
        write_frame(tmp_path, 0, np.zeros((4, 4, 3), np.uint8), np.ones((1, 5), np.float32),
                    label=np.zeros((3, 3), np.uint8))
    assert not (tmp_path / "image").exists() or not any((tmp_path / "image").iterdir())


def test_no_warnings_on_clean_sequence(make_sequence):
    path = make_sequence(frames=2)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        seq = load_sequence(path)
        [f.index for f in seq]
