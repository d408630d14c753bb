"""Small file helpers shared by the readers and writers: atomic writes, safe .npy and
image I/O with errors that name the file."""

from __future__ import annotations

import io
import os
import shutil
import tempfile
from contextlib import contextmanager
from pathlib import Path

import numpy as np

__all__ = [
    "atomic_write_bytes", "load_npy", "save_npy", "read_image", "read_label", "write_png",
    "encode_image", "read_uint16_png",
]


def _read_umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


#: The process's umask, read once at import: reading it means setting it, which another
#: thread writing a file at that moment would see (the generator writes on a second thread).
_UMASK = _read_umask()


def atomic_write_bytes(path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file in the same folder, then rename,
    so that a reader never sees a half-written file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        # mkstemp creates 0600 files; give the usual umask-based permissions instead.
        os.chmod(tmp, 0o666 & ~_UMASK)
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


def png_params(colour: bool) -> list[int]:
    """OpenCV's ``imencode`` parameters for a fast PNG of a rendered or label image.

    Level 1 with run-length strategy: as small as level 3 on rendered and label images,
    and fastest (measured: 26 ms vs 37 ms for a 1280x720 frame). PNG is lossless: the
    pixels read back are the same whatever the parameters.
    """
    cv2 = _cv2()
    params = [cv2.IMWRITE_PNG_COMPRESSION, 1, cv2.IMWRITE_PNG_STRATEGY,
              cv2.IMWRITE_PNG_STRATEGY_RLE]
    if hasattr(cv2, "IMWRITE_PNG_FILTER"):  # OpenCV 4.11+; libpng tries all five else
        # One row filter instead of libpng choosing among all five per row: "sub" on
        # colour (24 vs 34 ms for a rendered 1280x720 frame, 4 % larger; 6.7 vs 12.9 ms
        # and 5-7 % larger for chapter 02's 792x460 slider figure), none on labels and
        # instance ids, whose flat runs the RLE already takes (1.5 vs 7 ms and 3.5 vs
        # 17 ms).
        params += [cv2.IMWRITE_PNG_FILTER, cv2.IMWRITE_PNG_FILTER_SUB if colour
                   else cv2.IMWRITE_PNG_FILTER_NONE]
    return params


def encode_image(img: np.ndarray, ext: str = ".png", quality: int = 92) -> bytes:
    """Encode (H, W) uint8/uint16 or (H, W, 3) RGB uint8 as PNG or JPEG (deterministic)."""
    cv2 = _cv2()
    arr = np.asarray(img)
    if arr.dtype not in (np.uint8, np.uint16) or (arr.dtype == np.uint16 and arr.ndim != 2):
        raise ValueError(f"expected uint8 (or single-channel uint16), got {arr.dtype} "
                         f"{arr.shape}")
    if arr.ndim == 3:
        arr = cv2.cvtColor(arr, cv2.COLOR_RGB2BGR)
    if ext == ".png":
        params = png_params(colour=arr.ndim == 3)
    elif ext in (".jpg", ".jpeg"):
        params = [cv2.IMWRITE_JPEG_QUALITY, int(quality)]
    else:
        raise ValueError(f"unsupported image extension {ext!r}")
    ok, buf = cv2.imencode(ext, arr, params)
    if not ok:
        raise ValueError(f"image encoding to {ext} failed")
    return buf.tobytes()


def write_png(path, img: np.ndarray) -> None:
    """Write (H, W) uint8/uint16 or (H, W, 3) RGB uint8 as PNG atomically."""
    try:
        data = encode_image(img, ".png")
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from None
    atomic_write_bytes(path, data)


def read_uint16_png(path) -> np.ndarray:
    """Read a single-channel 16-bit PNG (e.g. an instance-id image) as (H, W) uint16."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"image not found: {path}")
    arr = _cv2().imread(str(path), _cv2().IMREAD_UNCHANGED)
    if arr is None or arr.ndim != 2:
        raise ValueError(f"{path}: expected a single-channel PNG")
    return arr.astype(np.uint16)


@contextmanager
def staged_dir(out):
    """A temporary folder beside ``out`` that replaces ``out`` when the block ends without
    an error and is removed otherwise: a failure leaves no half-written folder.

    Used by the ``frame`` command and the student copy.
    """
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    try:
        yield tmp
        if out.exists():
            shutil.rmtree(out)
        os.replace(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
