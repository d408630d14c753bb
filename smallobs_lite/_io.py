"""Small file helpers shared by the readers and writers: atomic writes, safe .npy and
image I/O with errors that name the file."""

from __future__ import annotations

import io
import os
import tempfile
from pathlib import Path

import numpy as np

__all__ = ["atomic_write_bytes", "load_npy", "save_npy", "read_image", "read_label", "write_png"]


def atomic_write_bytes(path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file in the same folder, then rename,
    so that a reader never sees a half-written file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def load_npy(path) -> np.ndarray:
    """``np.load`` with ``allow_pickle=False`` and errors that name the file."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"file not found: {path}")
    try:
        return np.load(path, allow_pickle=False)
    except ValueError as exc:
        # numpy says "cannot reshape array of size ..." for a truncated file and
        # "Object arrays cannot be loaded" for pickled content.
        raise ValueError(f"{path}: not a readable .npy array ({exc})") from None
    except (OSError, EOFError) as exc:
        raise ValueError(f"{path}: truncated or corrupt .npy file ({exc})") from None


def save_npy(path, arr: np.ndarray) -> None:
    """Write a .npy file atomically."""
    buf = io.BytesIO()
    np.save(buf, np.ascontiguousarray(arr), allow_pickle=False)
    atomic_write_bytes(path, buf.getvalue())


def _cv2():
    import cv2

    return cv2


def read_image(path) -> np.ndarray:
    """Read a PNG or JPEG as (H, W, 3) uint8 RGB; RGBA and grey images are converted."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"image not found: {path}")
    cv2 = _cv2()
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise ValueError(f"{path}: not a readable image (corrupt or unsupported format)")
    if img.dtype != np.uint8:
        raise ValueError(f"{path}: expected an 8-bit image, got {img.dtype}")
    if img.ndim == 2:
        return cv2.cvtColor(img, cv2.COLOR_GRAY2RGB)
    if img.shape[2] == 4:
        return cv2.cvtColor(img, cv2.COLOR_BGRA2RGB)
    if img.shape[2] == 3:
        return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)
    raise ValueError(f"{path}: unexpected number of channels {img.shape[2]}")


def read_label(path) -> np.ndarray:
    """Read a single-channel uint8 label PNG as (H, W) uint8."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"label image not found: {path}")
    cv2 = _cv2()
    lab = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if lab is None:
        raise ValueError(f"{path}: not a readable label image")
    if lab.dtype != np.uint8:
        raise ValueError(f"{path}: label image must be 8-bit, got {lab.dtype}")
    if lab.ndim == 3:
        # Some tools save grey labels as RGB with equal channels; anything else is a
        # colour visualisation, not class ids.
        if lab.shape[2] >= 3 and np.array_equal(lab[..., 0], lab[..., 1]) and np.array_equal(
            lab[..., 0], lab[..., 2]
        ):
            return np.ascontiguousarray(lab[..., 0])
        raise ValueError(f"{path}: label image must be single-channel class ids, got colour")
    return lab


def write_png(path, img: np.ndarray) -> None:
    """Write (H, W) or (H, W, 3) RGB uint8 as PNG atomically (deterministic bytes)."""
    cv2 = _cv2()
    arr = np.asarray(img)
    if arr.dtype != np.uint8:
        raise ValueError(f"{path}: write_png expects uint8, got {arr.dtype}")
    if arr.ndim == 3:
        arr = cv2.cvtColor(arr, cv2.COLOR_RGB2BGR)
    ok, buf = cv2.imencode(".png", arr, [cv2.IMWRITE_PNG_COMPRESSION, 3])
    if not ok:
        raise ValueError(f"{path}: PNG encoding failed")
    atomic_write_bytes(path, buf.tobytes())
