"""Frames and sequences in the Small Obstacle Dataset layout.

A sequence folder holds::

    <sequence>/
      calib.json                 # smallobs_lite addition; absent from the real release
      image/%010d.png            # 720x1280 RGBA or RGB (JPEG also accepted)
      labels/%010d.png           # optional per frame: 0 off-road, 1 road, 2-9 obstacle kinds
      velodyne/%010d.npy         # float32 (N, 5): x, y, z [m], intensity, ring (0 = lowest)
      odometry/%010d.npy         # optional: [tx, ty, tz, qx, qy, qz, qw], world <- LiDAR

Splits are ``<root>/{train,val,test}/<sequence>``. The release's LeGO-LOAM odometry files
are numbered from 1 while velodyne scans are numbered from 0; :func:`load_sequence`
detects that shift (``odometry_offset="auto"``) instead of silently pairing every scan
with the pose of the next one.

Explained in ``notebooks/00_setup_check.ipynb`` and ``notebooks/01_tour_of_the_data.ipynb``.
"""

from __future__ import annotations

import re
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..files import load_npy, read_image, read_label
from ..geometry import pose_from_odometry
from .camera import Calibration, published_calibration

__all__ = [
    "scan_problems",
    "Frame",
    "Sequence",
    "load_sequence",
    "as_sequences",
    "load_split",
    "check_points",
    "SPLITS",
    "IMAGE_EXTS",
    "write_frame",
]

SPLITS = ("train", "val", "test")
IMAGE_EXTS = (".png", ".jpg", ".jpeg")
_STEM = re.compile(r"^\d+$")


def check_points(points, source: str = "points", invalid: str = "raise") -> np.ndarray:
    """Validate a LiDAR scan and return it as contiguous float32 (N, 5).

    Parameters
    ----------
    points : (N, 5) array_like
        x, y, z [m], intensity, ring (integer-valued, >= 0).
    source : str
        Named in error messages (usually the file path).
    invalid : {"raise", "drop"}
        What to do with rows that have a non-finite value or zero range (the (0, 0, 0)
        placeholder some drivers write for a missing return): raise ``ValueError``, or
        drop them with a warning that gives the count.
    """
    if invalid not in ("raise", "drop"):
        raise ValueError(f"invalid: expected 'raise' or 'drop', got {invalid!r}")
    arr = np.asarray(points)
    if arr.ndim != 2 or arr.shape[1] != 5:
        raise ValueError(f"{source}: expected points of shape (N, 5) x,y,z,intensity,ring, "
                         f"got {arr.shape}")
    if not np.issubdtype(arr.dtype, np.floating) and not np.issubdtype(arr.dtype, np.integer):
        raise ValueError(f"{source}: expected a numeric array, got dtype {arr.dtype}")
    arr = np.ascontiguousarray(arr, dtype=np.float32)
    bad_val = ~np.all(np.isfinite(arr), axis=1)
    bad_rng = ~bad_val & np.all(arr[:, :3] == 0.0, axis=1)
    bad = bad_val | bad_rng
    if bad.any():
        what = []
        if bad_val.any():
            first = int(np.argmax(bad_val))
            what.append(f"{int(bad_val.sum())} with NaN/inf (first at row {first})")
        if bad_rng.any():
            first = int(np.argmax(bad_rng))
            what.append(f"{int(bad_rng.sum())} at zero range (first at row {first})")
        msg = f"{source}: invalid points: {', '.join(what)}"
        if invalid == "raise":
            raise ValueError(msg + "; pass invalid='drop' to drop them")
        if invalid != "drop":
            raise ValueError(f"invalid: expected 'raise' or 'drop', got {invalid!r}")
        warnings.warn(msg + "; dropped", stacklevel=2)
        arr = arr[~bad]
    ring = arr[:, 4]
    if arr.shape[0] and (np.any(ring < 0) or np.any(ring != np.round(ring))):
        raise ValueError(f"{source}: field 'ring' (column 4) must hold non-negative integers")
    return arr


#: Farther than any automotive LiDAR's rated range [m]: a median beyond it means units.
_MAX_PLAUSIBLE_MEDIAN_RANGE = 250.0


def scan_problems(points, source: str = "points", range_bound: float | None = None
                  ) -> list[str]:
    """What looks wrong with a (valid, (N, 5)) scan, each with its likely cause and fix:
    units (a median range far beyond a LiDAR's), no intensity, no ring field. Empty when
    nothing does. Readers warn with these; :func:`smallobs_lite.pipeline.run_frame`
    records them in its diagnostics.

    ``range_bound``: a bound [m] on the range of every point, when the caller has one
    (``run_frame``: the largest of its ring scan's float32 ranges, when that holds every
    row). Below 249.75 m no median can reach the 250 m limit, so none is computed. Not
    a sensor's maximum range: a scan in millimetres has ranges far beyond it.

    Explained in ``notebooks/08_your_own_data.ipynb``.
    """
    P = np.asarray(points)
    out = []
    if len(P) == 0:
        return [f"{source}: the scan is empty"]
    if range_bound is not None and range_bound < 0.999 * _MAX_PLAUSIBLE_MEDIAN_RANGE:
        return _field_problems(P, source)
    xyz = np.asarray(P[:, :3], np.float64)
    sq = np.einsum("ij,ij->i", xyz, xyz)  # squared range: the median is all that is needed
    sq = sq[np.isfinite(sq)]
    # The median exceeds the limit only if at least half the values do: count first (a
    # tenth of the median's cost on every frame), take the median only then.
    far = np.count_nonzero(sq > _MAX_PLAUSIBLE_MEDIAN_RANGE ** 2)
    med = float(np.sqrt(np.median(sq))) if sq.size and 2 * far >= sq.size else float("nan")
    if med > _MAX_PLAUSIBLE_MEDIAN_RANGE:
        out.append(f"{source}: median range {med:.0f} m is far beyond a LiDAR's (a VLP-16 "
                   "reaches 100 m): the scan is probably in millimetres; divide x, y, z by "
                   "1000")
    return out + _field_problems(P, source)


def _field_problems(P: np.ndarray, source: str) -> list[str]:
    out = []
    if len(P) > 100 and not np.any(P[:, 3]):
        out.append(f"{source}: intensity (column 3) is 0 everywhere: the file has no "
                   "intensity field; the 'ground' road estimate needs it")
    if len(P) > 100 and not np.any(P[:, 4]):
        out.append(f"{source}: ring (column 4) is 0 everywhere: the file has no ring field; "
                   "recover rings from elevation (assign_rings, or the reader's "
                   "elevations_deg) or from scan order (rings_from_scan_order)")
    return out


@dataclass
class Frame:
    """One time step: camera image, optional label, LiDAR scan and optional pose.

    Attributes
    ----------
    image : (H, W, 3) uint8 RGB
    label : (H, W) uint8 or None
        0 off-road, 1 road, 2-9 small-obstacle kinds.
    points : (N, 5) float32
        x, y, z [m] in the LiDAR frame, intensity, ring (0 = lowest laser).
    pose : (4, 4) float64 or None
        ``T_world_lidar`` from the odometry file.
    index : int
        The frame number in the file names.
    """

    image: np.ndarray
    label: np.ndarray | None
    points: np.ndarray
    pose: np.ndarray | None
    index: int


def _stems(folder: Path, exts: tuple[str, ...]) -> dict[int, Path]:
    out: dict[int, Path] = {}
    if not folder.is_dir():
        return out
    for p in folder.iterdir():
        if p.suffix.lower() in exts and _STEM.match(p.stem):
            k = int(p.stem)
            if k in out:
                raise ValueError(f"{folder}: two files for frame {k}: {out[k].name} and {p.name}")
            out[k] = p
    return out


@dataclass(frozen=True)
class SequenceFiles:
    """The files of a sequence folder, by frame number (what :func:`load_sequence` found)."""

    frames: list[int]
    images: dict[int, Path]
    scans: dict[int, Path]
    labels: dict[int, Path]
    odometry: dict[int, Path]


class Sequence:
    """A lazily read sequence: indexing reads that frame's files, nothing is cached.

    Supports ``len(seq)``, ``seq[i]`` (negative too), ``seq[a:b:c]`` (another Sequence)
    and iteration. ``seq.indices`` are the frame numbers of the files. Made by
    :func:`load_sequence`.
    """

    def __init__(self, path: Path, calibration: Calibration, files: SequenceFiles,
                 odometry_offset: int = 0, invalid_points: str = "raise") -> None:
        self.path = path
        self.name = path.name
        self.calibration = calibration
        self.indices = list(files.frames)
        self.odometry_offset = odometry_offset
        self._images, self._scans = files.images, files.scans
        self._labels, self._odom = files.labels, files.odometry
        self._invalid = invalid_points

    def odometry_file(self, k: int) -> Path | None:
        """The odometry file of frame number ``k`` (offset applied), or None."""
        return self._odom.get(k + self.odometry_offset)

    def __len__(self) -> int:
        return len(self.indices)

    def __repr__(self) -> str:
        return (f"Sequence(name={self.name!r}, frames={len(self)}, "
                f"labelled={self.num_labelled}, path='{self.path}')")

    @property
    def num_labelled(self) -> int:
        return sum(1 for k in self.indices if k in self._labels)

    def has_label(self, i: int) -> bool:
        """Whether position ``i`` (not frame number) has a label file."""
        return self.indices[i] in self._labels

    @property
    def labelled_frames(self) -> list[int]:
        """The frame numbers (as in the file names) that have a label file, in order."""
        return [int(k) for k in self.indices if k in self._labels]

    def __iter__(self):
        for i in range(len(self)):
            yield self[i]

    def __getitem__(self, i):
        if isinstance(i, slice):
            sub = Sequence.__new__(Sequence)
            sub.__dict__.update(self.__dict__)
            sub.indices = self.indices[i]
            return sub
        if isinstance(i, (bool, np.bool_)) or not isinstance(i, (int, np.integer)):
            raise TypeError(f"Sequence indices must be integers or slices, not {type(i).__name__}")
        n = len(self)
        if not -n <= i < n:
            raise IndexError(f"frame position {i} out of range for {self.name} ({n} frames)")
        return self.read_frame(self.indices[int(i)])

    def read_points(self, k: int) -> np.ndarray:
        """The (N, 5) float32 scan of frame number ``k``."""
        path = self._scans.get(k, self.path / "velodyne" / f"{k:010d}.npy")
        return check_points(load_npy(path), source=str(path), invalid=self._invalid)

    def read_label(self, k: int) -> np.ndarray | None:
        """The (H, W) uint8 label of frame number ``k``, or None where it has no label file,
        checked against the calibration's size: what :meth:`read_frame` reads as the
        label, here without decoding the image (most of a frame's read time), for a stage
        that needs only labels and scans."""
        path = self._labels.get(k)
        if path is None:
            return None
        label = read_label(path)
        c = self.calibration
        if label.shape != (c.height, c.width):
            raise ValueError(f"{path}: label size {label.shape[1]}x{label.shape[0]} differs "
                             f"from the calibration's {c.width}x{c.height}")
        return label

    def read_pose(self, k: int) -> np.ndarray | None:
        """``T_world_lidar`` of frame number ``k``, or None without an odometry file."""
        path = self.odometry_file(k)
        if path is None:
            return None
        v = load_npy(path)
        try:
            return pose_from_odometry(v)
        except ValueError as exc:
            raise ValueError(f"{path}: {exc}") from None

    def read_frame(self, k: int) -> Frame:
        """Read every file of frame number ``k`` (not position)."""
        img_path = self._images.get(k)
        if img_path is None:
            raise FileNotFoundError(f"{self.path / 'image'}: no image for frame {k}")
        image = read_image(img_path)
        c = self.calibration
        if (image.shape[1], image.shape[0]) != (c.width, c.height):
            raise ValueError(
                f"{img_path}: image size {image.shape[1]}x{image.shape[0]} differs from the "
                f"calibration's {c.width}x{c.height}"
            )
        # the label against the calibration, and so against the image
        return Frame(image=image, label=self.read_label(k), points=self.read_points(k),
                     pose=self.read_pose(k), index=k)


def _detect_offset(scans: dict[int, Path], odom: dict[int, Path], path: Path) -> int:
    if not odom or not scans:
        return 0
    s, o = set(scans), set(odom)
    if min(o) == min(s) + 1 and min(s) not in o:
        # LeGO-LOAM numbering starts at 1 where velodyne starts at 0.
        return 1
    return 0


def load_sequence(
    path,
    odometry_offset: int | str = "auto",
    invalid_points: str = "raise",
    skip_incomplete: bool = False,
) -> Sequence:
    """Open a sequence folder in the Small Obstacle Dataset layout (module docstring).

    Parameters
    ----------
    path : path-like
        The sequence folder (``.../test/stadium_3``).
    odometry_offset : int or "auto"
        Odometry file number minus velodyne file number. ``"auto"`` picks 1 when the
        odometry files start one later than the scans (the release's LeGO-LOAM numbering),
        else 0.
    invalid_points : {"raise", "drop"}
        Policy for NaN/inf or zero-range points, see :func:`check_points`.
    skip_incomplete : bool
        A frame with an image but no scan is an error unless this is True, in which case
        such frames are left out with a warning.

    Returns
    -------
    Sequence
        Frames are the numbers of the files in ``image/``. Without calib.json the
        dataset's published intrinsics are used and a warning says so.

    Explained in ``notebooks/00_setup_check.ipynb``.
    """
    path = Path(path).expanduser().resolve()
    if not path.is_dir():
        raise FileNotFoundError(f"sequence folder not found: {path}")
    if invalid_points not in ("raise", "drop"):
        raise ValueError(f"invalid_points: expected 'raise' or 'drop', got {invalid_points!r}")
    for sub in ("image", "velodyne"):
        if not (path / sub).is_dir():
            raise FileNotFoundError(f"{path}: missing folder '{sub}/' (Small Obstacle layout)")
    images = _stems(path / "image", IMAGE_EXTS)
    scans = _stems(path / "velodyne", (".npy",))
    labels = _stems(path / "labels", (".png",))
    odom = _stems(path / "odometry", (".npy",))
    if not images:
        raise FileNotFoundError(f"{path / 'image'}: no frame images (%010d.png or .jpg)")
    no_scan = sorted(set(images) - set(scans))
    frames = sorted(images)
    if no_scan:
        shown = ", ".join(f"{k:010d}.npy" for k in no_scan[:3])
        msg = f"{path / 'velodyne'}: {len(no_scan)} frame(s) have an image but no scan ({shown}...)"
        if not skip_incomplete:
            raise FileNotFoundError(msg + "; pass skip_incomplete=True to leave them out")
        warnings.warn(msg + "; left out", stacklevel=2)
        frames = [k for k in frames if k in scans]
        if not frames:
            raise FileNotFoundError(f"{path}: no frame has both an image and a scan")
    stray = sorted(set(labels) - set(images))
    if stray:
        raise ValueError(f"{path / 'labels'}: label(s) without an image, e.g. {stray[0]:010d}.png")
    if odometry_offset == "auto":
        offset = _detect_offset(scans, odom, path)
    elif isinstance(odometry_offset, (int, np.integer)) and not isinstance(odometry_offset, bool):
        offset = int(odometry_offset)
    else:
        raise ValueError(f"odometry_offset: expected an int or 'auto', got {odometry_offset!r}")
    calib_path = path / "calib.json"
    if calib_path.is_file():
        calib = Calibration.load(calib_path)
    else:
        warnings.warn(
            f"{path}: no calib.json; using the Small Obstacle Dataset's published intrinsics "
            "(fx=fy=692.65 px, 1280x720) and an axis-change-only extrinsic: overlays are "
            "approximate until refined (chapter 05)",
            stacklevel=2,
        )
        calib = published_calibration()
    return Sequence(path, calib, SequenceFiles(frames, images, scans, labels, odom), offset,
                    invalid_points)


def as_sequences(items) -> list[Sequence]:
    """Each of ``items`` as a :class:`Sequence`: a Sequence as it is, a folder opened with
    :func:`load_sequence` (what every function that takes "sequences or folders" does)."""
    return [s if isinstance(s, Sequence) else load_sequence(s) for s in items]


def load_split(root, split: str) -> list[Path]:
    """Sequence folders of one split, ``<root>/<split>/<sequence>``, sorted by name.

    Parameters
    ----------
    root : path-like
        The dataset root holding ``train/``, ``val/``, ``test/``.
    split : {"train", "val", "test"}
    """
    if split not in SPLITS:
        raise ValueError(f"split: expected one of {SPLITS}, got {split!r}")
    folder = Path(root).expanduser().resolve() / split
    if not folder.is_dir():
        raise FileNotFoundError(f"split folder not found: {folder}")
    seqs = sorted(p for p in folder.iterdir() if p.is_dir() and (p / "image").is_dir())
    if not seqs:
        raise FileNotFoundError(f"{folder}: no sequence folders (each needs an image/ folder)")
    return seqs


def write_frame(
    seq_dir,
    index: int,
    image: np.ndarray,
    points: np.ndarray,
    label: np.ndarray | None = None,
    odometry: np.ndarray | None = None,
) -> None:
    """Write one frame in the Small Obstacle Dataset layout (each file atomically).

    Parameters
    ----------
    seq_dir : path-like, the sequence folder.
    index : int, the frame number (file names ``%010d``).
    image : (H, W, 3) uint8 RGB.
    points : (N, 5) float32 x, y, z [m], intensity, ring.
    label : (H, W) uint8 or None.
    odometry : (7,) [tx, ty, tz, qx, qy, qz, qw] or None.
    """
    from ..files import save_npy, write_png

    seq_dir = Path(seq_dir)
    name = f"{int(index):010d}"
    img = np.asarray(image)
    if img.ndim != 3 or img.shape[2] != 3 or img.dtype != np.uint8:
        raise ValueError(f"image: expected (H, W, 3) uint8, got {img.shape} {img.dtype}")
    pts = check_points(points, source="points")
    if label is not None:
        label = np.asarray(label)
        if label.shape != img.shape[:2] or label.dtype != np.uint8:
            raise ValueError(f"label: expected {img.shape[:2]} uint8, got {label.shape} "
                             f"{label.dtype}")
    write_png(seq_dir / "image" / f"{name}.png", img)
    save_npy(seq_dir / "velodyne" / f"{name}.npy", pts)
    if label is not None:
        write_png(seq_dir / "labels" / f"{name}.png", label)
    if odometry is not None:
        odo = np.asarray(odometry, dtype=np.float64).reshape(-1)
        pose_from_odometry(odo)  # validates
        save_npy(seq_dir / "odometry" / f"{name}.npy", odo)
