"""KITTI readers: Velodyne ``.bin`` scans and object-benchmark ``calib.txt`` files.

KITTI's HDL-64E has 64 lasers; :func:`read_kitti_velodyne` recovers each point's laser
from the file order (laser by laser), so that :func:`smallobs_lite.data.keep_rings` can
thin the scan to VLP-16-like rings (:func:`smallobs_lite.data.rings_closest_to` says which
it kept: the HDL-64E tops out at +2 deg).

Explained in ``notebooks/08_your_own_data.ipynb``.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

from ..geometry import check_rigid
from .camera import Calibration
from .rings import HDL64E_ELEVATIONS_DEG, assign_rings, rings_from_scan_order
from .sequence import check_points, scan_problems

__all__ = ["read_kitti_velodyne", "read_kitti_calib", "KITTI_IMAGE_SIZE", "RING_SOURCES"]

#: The most common size of KITTI's rectified colour images; it varies by a few pixels
#: between drives, so :func:`read_kitti_calib` takes the real one from the image.
KITTI_IMAGE_SIZE = (1242, 375)


RING_SOURCES = ("auto", "order", "elevation")


def _bin_layout(raw: bytes, path: Path) -> np.ndarray:
    """The (N, 4) float32 array of a KITTI .bin, refusing the layouts it is often confused
    with (float64, xyz only), each with the fix."""
    n = len(raw)
    if n % 16:
        hint = " (a multiple of 12: an x, y, z-only file? KITTI stores x, y, z, reflectance)" \
            if n % 12 == 0 else ""
        raise ValueError(f"{path}: size {n} bytes is not a multiple of 16 (4 float32 per "
                         f"point): truncated or not a KITTI scan{hint}")
    xyzi = np.frombuffer(raw, dtype="<f4").reshape(-1, 4)
    if not len(xyzi):
        raise ValueError(f"{path}: the file is empty (0 points)")
    with np.errstate(all="ignore"):
        r = np.sqrt(np.sum(np.asarray(xyzi[:, :3], np.float64) ** 2, axis=1))
    bad = ~np.isfinite(r) | (r < 1e-6) | (r > 1e4)
    if n % 32 == 0 and bad.mean() > 0.05:
        as64 = np.frombuffer(raw, dtype="<f8").reshape(-1, 4)
        with np.errstate(all="ignore"):
            r64 = np.sqrt(np.sum(as64[:, :3] ** 2, axis=1))
        if np.mean(np.isfinite(r64) & (r64 > 0.1) & (r64 < 1e4)) > 0.9:
            raise ValueError(f"{path}: {bad.mean():.0%} of the points have implausible ranges "
                             "as float32, but the file reads well as float64: it holds "
                             "doubles. Fix: np.fromfile(path, np.float64).astype(np.float32)"
                             ".tofile(new_path)")
    refl = xyzi[:, 3]
    fin = np.isfinite(refl)
    if fin.any() and (np.mean(refl[fin] < 0) > 0.05 or np.mean(np.abs(refl[fin]) > 255) > 0.05):
        raise ValueError(f"{path}: column 4 is not a reflectance (negative or above 255 for "
                         f"{np.mean((refl[fin] < 0) | (np.abs(refl[fin]) > 255)):.0%} of the "
                         "points): an x, y, z-only file, or another layout? KITTI stores "
                         "x, y, z, reflectance as float32")
    return xyzi


def read_kitti_velodyne(path, elevations_deg=None, rings: str = "auto",
                        invalid: str = "raise") -> np.ndarray:
    """Read a KITTI Velodyne scan (``.bin``, float32 N x 4: x, y, z, reflectance).

    Parameters
    ----------
    path : path-like
    elevations_deg : (R,) array_like, optional
        Laser elevations for ring recovery by elevation; default the nominal HDL-64E table.
    rings : {"auto", "order", "elevation"}
        Where the ring ids come from. KITTI files store the scan laser after laser, each
        one a 360-degree sweep, so ``"order"`` recovers each point's true laser from the
        file order (:func:`smallobs_lite.data.rings_from_scan_order`). ``"elevation"``
        takes the nearest entry of the elevation table (nominal HDL-64E: a unit's own
        lasers differ by tenths of a degree, so many points get a neighbouring ring).
        ``"auto"`` (default): the order when the file is laser by laser, else the table
        with a warning that says so.
    invalid : {"raise", "drop"}
        Policy for NaN/inf or zero-range points (see :func:`check_points`).

    Returns
    -------
    (N, 5) float32 x, y, z [m], intensity (reflectance 0..1), ring (0 = lowest).

    Explained in ``notebooks/08_your_own_data.ipynb``.
    """
    if rings not in RING_SOURCES:
        raise ValueError(f"rings: expected one of {RING_SOURCES}, got {rings!r}")
    path = Path(path).expanduser()
    if not path.is_file():
        raise FileNotFoundError(f"KITTI scan not found: {path}")
    xyzi = _bin_layout(path.read_bytes(), path)
    pts = np.zeros((xyzi.shape[0], 5), dtype=np.float32)
    pts[:, :4] = xyzi
    finite = np.all(np.isfinite(xyzi[:, :3]), axis=1)
    if finite.any():
        ring = None
        if rings in ("auto", "order"):
            ring, why = rings_from_scan_order(xyzi[finite])
            if ring is None and rings == "order":
                raise ValueError(f"{path}: rings='order': {why}")
            if ring is None:
                table = "the elevations_deg given" if elevations_deg is not None else \
                    "the nominal HDL-64E table (pass the sensor's elevations_deg for " \
                    "better rings)"
                warnings.warn(f"{path}: rings from {table}: {why}", stacklevel=2)
        if ring is None:
            # The nominal table is off by a few tenths of a degree per unit by design:
            # only a gross mismatch (another sensor altogether) should warn.
            ring = assign_rings(xyzi[finite], HDL64E_ELEVATIONS_DEG, max_error_deg=0.5,
                                source=str(path)) if elevations_deg is None else \
                assign_rings(xyzi[finite], elevations_deg, source=str(path))
        pts[finite, 4] = ring
    points = check_points(pts, source=str(path), invalid=invalid)
    for problem in scan_problems(points, str(path)):
        if "ring (column 4)" not in problem:  # a single-laser file is ring 0 by design
            warnings.warn(problem, stacklevel=2)
    return points


def _parse_kitti_calib(path: Path) -> dict[str, np.ndarray]:
    out: dict[str, np.ndarray] = {}
    for lineno, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
        if not line.strip() or ":" not in line:
            continue
        key, vals = line.split(":", 1)
        try:
            out[key.strip()] = np.array([float(v) for v in vals.split()], dtype=np.float64)
        except ValueError:
            raise ValueError(f"{path}:{lineno}: field '{key.strip()}' is not numeric") from None
    return out


def read_kitti_calib(path, image_size: tuple[int, int] | None = None,
                     image=None) -> Calibration:
    """Calibration of KITTI's left colour camera (P2) from an object-benchmark calib.txt.

    KITTI projects with ``x = P2 @ R0_rect @ Tr_velo_to_cam @ X``. With
    ``P2 = K [I | t2]`` (t2: offset of camera 2 from the rectified reference camera),
    the package's form is ``K`` and ``T_cam_lidar = [I | t2] @ R0_rect @ Tr_velo_to_cam``.

    Parameters
    ----------
    path : path-like, the calib.txt with lines ``P2:``, ``R0_rect:``, ``Tr_velo_to_cam:``.
    image_size : (width, height) [px], or
    image : the frame's image (an array, or the path of the image file).
        KITTI calib files do not hold the image size, and it varies between drives
        (1242 x 375, 1224 x 370, ...): give one of the two.

    Returns
    -------
    Calibration (rectified images: no distortion).
    """
    path = Path(path).expanduser()
    if not path.is_file():
        raise FileNotFoundError(f"KITTI calibration not found: {path}")
    if image_size is None and image is None:
        raise ValueError(f"{path}: a KITTI calib.txt holds no image size; pass image_size="
                         "(width, height) or image= (the frame's image or its path)")
    if image is not None:
        if isinstance(image, (str, Path)):
            from ..files import read_image

            image = read_image(Path(image).expanduser())
        h, w = np.asarray(image).shape[:2]
        if image_size is not None and tuple(image_size) != (w, h):
            raise ValueError(f"image_size {tuple(image_size)} differs from the image's "
                             f"{w}x{h}")
        image_size = (w, h)
    f = _parse_kitti_calib(path)
    need = {"P2": 12, "R0_rect": 9, "Tr_velo_to_cam": 12}
    for key, size in need.items():
        if key not in f:
            raise ValueError(f"{path}: missing field '{key}'")
        if f[key].size != size:
            raise ValueError(f"{path}: field '{key}' has {f[key].size} values, expected {size}")
    P2 = f["P2"].reshape(3, 4)
    K = P2[:, :3].copy()
    if abs(K[1, 0]) > 1e-9 or abs(K[2, 0]) > 1e-9 or abs(K[2, 1]) > 1e-9:
        raise ValueError(f"{path}: field 'P2' is not of the form K [I | t] with K upper triangular")
    scale = K[2, 2]
    if scale <= 0:
        raise ValueError(f"{path}: field 'P2' has a non-positive K[2, 2]")
    t2 = np.linalg.solve(K, P2[:, 3])
    K /= scale
    R0 = np.eye(4)
    R0[:3, :3] = f["R0_rect"].reshape(3, 3)
    Tr = np.eye(4)
    Tr[:3, :] = f["Tr_velo_to_cam"].reshape(3, 4)
    C = np.eye(4)
    C[:3, 3] = t2
    try:
        check_rigid(R0, f"{path}: field 'R0_rect'", tol=1e-4)
        check_rigid(Tr, f"{path}: field 'Tr_velo_to_cam'", tol=1e-4)
    except ValueError as exc:
        raise ValueError(f"{exc} (not a rigid transform)") from None
    w, h = image_size
    return Calibration(
        K=K, T_cam_lidar=C @ R0 @ Tr, width=w, height=h,
        source=f"KITTI calib {path.name}: P2, R0_rect, Tr_velo_to_cam",
        _origin=str(path),
    )
