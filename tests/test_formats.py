"""Single-frame readers (KITTI, PCD + image + calib.json) and the exporters that build
such samples (notebook 08): round trips and clear errors."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from smallobs_lite.data import VLP16_ELEVATIONS_DEG, load_sequence
from smallobs_lite.data.formats import (
    export_kitti_frame,
    export_pcd_frame,
    export_sod_sequence,
    load_kitti_frame,
    load_pcd_frame,
)
from smallobs_lite.data.paths import sample_sequence
from smallobs_lite.segmenter.inputs import frame_input


@pytest.fixture(scope="module")
def sample():
    seq = sample_sequence("test", 0)
    return seq, seq.read_frame(seq.indices[6])


def test_kitti_round_trip(sample, tmp_path):
    seq, fr = sample
    export_kitti_frame(fr, seq.calibration, tmp_path / "k", index=7)
    assert (tmp_path / "k" / "velodyne" / "000007.bin").stat().st_size == len(fr.points) * 16
    got, cal = load_kitti_frame(tmp_path / "k", 7, elevations_deg=VLP16_ELEVATIONS_DEG)
    np.testing.assert_array_equal(got.points[:, :4], fr.points[:, :4])
    assert np.mean(got.points[:, 4] == fr.points[:, 4]) > 0.99  # rings from elevation
    np.testing.assert_allclose(cal.T_cam_lidar, seq.calibration.T_cam_lidar, atol=1e-9)
    np.testing.assert_allclose(cal.K, seq.calibration.K, atol=1e-9)
    assert (cal.width, cal.height) == (seq.calibration.width, seq.calibration.height)
    np.testing.assert_array_equal(got.image, fr.image)
    np.testing.assert_array_equal(got.label, fr.label)


def test_pcd_round_trip_and_frame_input(sample, tmp_path):
    seq, fr = sample
    paths = export_pcd_frame(fr, seq.calibration, tmp_path / "p")
    got, cal = load_pcd_frame(paths["pcd"], paths["image"], paths["calib"])
    np.testing.assert_array_equal(got.points, fr.points)
    np.testing.assert_array_equal(got.image, fr.image)
    x = frame_input(got, cal, "rgb+cm")
    assert x.shape == (4, 180, 320) and x.dtype == np.float32
    assert x[3].max() == pytest.approx(1.0) and 0 <= x.min() and x.max() <= 1
    assert frame_input(got, cal, "rgb").shape == (3, 180, 320)
    with pytest.raises(ValueError, match="needs a sequence"):
        frame_input(got, cal, "rgb+cm+tp")


def test_sod_layout_export_keeps_the_release_quirks(sample, tmp_path):
    seq, _ = sample
    dest = export_sod_sequence(seq, tmp_path / "test" / "mine", frames=seq.indices[:3])
    assert sorted(p.name for p in (dest / "odometry").iterdir())[0] == "0000000001.npy"
    import cv2

    img = cv2.imread(str(dest / "image" / f"{seq.indices[0]:010d}.png"), cv2.IMREAD_UNCHANGED)
    assert img.shape[2] == 4  # RGBA, as in the release
    s = load_sequence(dest)
    assert s.odometry_offset == 1 and len(s) == 3
    a, b = s.read_frame(s.indices[1]), seq.read_frame(seq.indices[1])
    np.testing.assert_array_equal(a.image, b.image)
    np.testing.assert_allclose(a.pose, b.pose)
    with pytest.raises(FileExistsError, match="not empty"):
        export_sod_sequence(seq, dest)
    # Without calib.json the loader falls back to the published intrinsics, and says so.
    bare = export_sod_sequence(seq, tmp_path / "bare", frames=seq.indices[:1], with_calib=False)
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        load_sequence(bare)
    assert any("published" in str(x.message) for x in w)


def test_bad_inputs_name_the_file(sample, tmp_path):
    seq, fr = sample
    paths = export_pcd_frame(fr, seq.calibration, tmp_path / "p")
    with pytest.raises(FileNotFoundError, match="nope.png"):
        load_pcd_frame(paths["pcd"], tmp_path / "nope.png", paths["calib"])
    small = seq.calibration.with_extrinsics(seq.calibration.T_cam_lidar)
    small.width = 640
    small.save(tmp_path / "small.json")
    with pytest.raises(ValueError, match=r"image.png: image is 1280x720 px but the calibration"):
        load_pcd_frame(paths["pcd"], paths["image"], tmp_path / "small.json")
    with pytest.raises(FileNotFoundError, match="KITTI folder"):
        load_kitti_frame(tmp_path / "missing")
    export_kitti_frame(fr, seq.calibration, tmp_path / "k")
    with pytest.raises(FileNotFoundError, match="000001.png"):
        load_kitti_frame(tmp_path / "k", 1)
    with pytest.raises(ValueError, match="1280x720 px but the calibration says 640x720"):
        frame_input(fr, small)


def test_png_encoding_is_lossless_for_every_kind_the_generator_writes(sample, tmp_path):
    """Colour (row filter "sub"), labels and instance ids (no filter, uint16 too): the
    pixels read back are the ones written, on a rendered sample frame and on noise (the
    filters only change how well the bytes compress, never what they decode to)."""
    import cv2

    from smallobs_lite.files import encode_image, read_image, read_label, read_uint16_png

    _, fr = sample
    rng = np.random.default_rng(0)
    cases = [(fr.image, read_image), (fr.label, read_label),
             (rng.integers(0, 256, (37, 53, 3), dtype=np.uint8), read_image),
             (rng.integers(0, 65536, (37, 53), dtype=np.uint16), read_uint16_png)]
    for i, (img, read) in enumerate(cases):
        path = tmp_path / f"{i}.png"
        path.write_bytes(encode_image(img))
        assert np.array_equal(read(path), img), i
        assert cv2.imread(str(path), cv2.IMREAD_UNCHANGED).dtype == img.dtype
