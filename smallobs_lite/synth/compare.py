""""The same data" across CPUs: what must be identical and what may differ, and by how much.

The generator is deterministic on one machine (same preset and seed, same bytes). On
another CPU the libraries' math kernels round some floats' last bits otherwise (see
:mod:`smallobs_lite.cpu`), so its files are compared by the rule below, not by their
bytes. Everything discrete, whose change would change a label or a score, must be
identical; floats may differ within a bound far below anything the method can see.

================================  ==================================================
file                              the same when
================================  ==================================================
``labels/*.png``                  every pixel identical (decoded)
``ground_truth/instances/*.png``  every pixel identical (decoded)
``ground_truth/lidar_labels``     identical arrays
``velodyne/*.npy``                same returns in the same order: ring and intensity
                                  identical, x, y, z within ``POINT_TOL_M`` (10 um,
                                  a float32 step at 100 m; a range quantum of the
                                  simulated VLP-16 is 2 mm)
``image/*``                        at most ``IMAGE_MAX_SHARE`` (0.01 %) of a frame's
                                  pixels differ, by any amount: the shading of the
                                  same surface (the labels are identical), whose
                                  float rounding or lit-side test can tip
``odometry``, ``ground_truth/poses``  within ``POSE_TOL`` (1e-9 m, 1e-9 in a
                                  quaternion component)
``*.json``                        same keys, strings, booleans and integers; a float
                                  written rounded to 3-6 decimals within one unit
                                  of its last decimal (it can round the other way),
                                  any other float within ``POSE_TOL``
anything else                     identical bytes
================================  ==================================================

Why these bounds: the ray caster's inputs are snapped to grids (:func:`~smallobs_lite.
synth.world.snap`) and the LiDAR's hit distances are recomputed in float64 from the hit
triangle (:meth:`~smallobs_lite.synth.world.World.exact_hits`), so which surface a ray
hits and where do not depend on the CPU's math kernels. Measured on the sample set
against a generation on an AMD EPYC (AVX2): under the narrowed dispatch of
:func:`smallobs_lite.cpu.narrowed_dispatch_env`, and on an emulated CPU without AVX2 or
FMA (``qemu-x86_64 -cpu SandyBridge``: every library and the ray caster on other
kernels), labels, instances, LiDAR labels and scans identical; images: at most 3 and 14
pixels of a frame (0.0015 %), by up to 1 and 7 grey levels; poses and odometry within
7e-16. The shading's pixels move by a grey level where a float rounds the other way,
and by a few where the 3x3 lens blur spreads one tipped pixel; 0.01 % is 92 pixels of a
1280x720 frame, invisible to template matching (40x40 patches) and to the network.

Explained in ``notebooks/00_setup_check.ipynb``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

__all__ = ["compare_data", "DataComparison", "FileDifference", "POINT_TOL_M",
           "IMAGE_MAX_SHARE", "POSE_TOL"]

POINT_TOL_M = 1e-5  # [m]: float32 rounding at 100 m, far below a 2 mm range quantum
IMAGE_MAX_SHARE = 1e-4  # of a frame's pixels
POSE_TOL = 1e-9  # [m] and quaternion units

_SKIP = {"MANIFEST.sha256", "README.md"}


@dataclass(frozen=True)
class FileDifference:
    """One file that is not byte-identical: what differs, and whether the rule allows it."""

    path: str  # relative to the data folder, with '/'
    rule: str  # the rule applied
    measure: str  # what was measured
    ok: bool  # within the rule's bound


@dataclass
class DataComparison:
    """The outcome of :func:`compare_data`."""

    reference: Path
    other: Path
    files: int = 0  # files compared
    identical: int = 0  # byte-identical among them
    differences: list[FileDifference] = field(default_factory=list)

    @property
    def violations(self) -> list[FileDifference]:
        """Differences beyond their rule's bound (empty: the same data)."""
        return [d for d in self.differences if not d.ok]

    def summary(self) -> str:
        """A few lines: counts, then every violation, then the largest allowed ones."""
        allowed = [d for d in self.differences if d.ok]
        lines = [f"{self.other} against {self.reference}: {self.files} files, "
                 f"{self.identical} byte-identical, {len(allowed)} within the cross-CPU "
                 f"rule, {len(self.violations)} beyond it"]
        lines += [f"  BEYOND  {d.path}: {d.rule}: {d.measure}" for d in self.violations]
        lines += [f"  within  {d.path}: {d.measure}" for d in allowed[:20]]
        if len(allowed) > 20:
            lines.append(f"  ... and {len(allowed) - 20} more within the rule")
        return "\n".join(lines)


def _files(root: Path) -> dict[str, Path]:
    return {p.relative_to(root).as_posix(): p for p in sorted(root.rglob("*"))
            if p.is_file() and p.name not in _SKIP
            and not any(part.startswith(".") for part in p.relative_to(root).parts)}


def _read_image(path: Path) -> np.ndarray:
    import cv2

    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise ValueError(f"{path}: not a readable image")
    return img


def _load(path: Path) -> np.ndarray:
    from ..files import load_npy

    return load_npy(path)


def _exact(a: np.ndarray, b: np.ndarray, rule: str) -> tuple[str, str, bool]:
    if a.shape != b.shape:
        return rule, f"shape {a.shape} vs {b.shape}", False
    n = int(np.count_nonzero(a != b))
    return rule, f"{n} of {a.size} values differ", n == 0


def _scan(a: np.ndarray, b: np.ndarray) -> tuple[str, str, bool]:
    rule = "same returns, rings and intensities; xyz within 10 um"
    if a.shape != b.shape:
        return rule, f"shape {a.shape} vs {b.shape}", False
    xyz = float(np.abs(a[:, :3].astype(np.float64) - b[:, :3]).max(initial=0.0))
    other = int(np.count_nonzero(a[:, 3:] != b[:, 3:]))
    ok = xyz <= POINT_TOL_M and other == 0
    return rule, f"xyz up to {xyz * 1e3:.3f} mm, {other} rings or intensities differ", ok


def _image(a: np.ndarray, b: np.ndarray) -> tuple[str, str, bool]:
    rule = f"at most {IMAGE_MAX_SHARE:.2%} of the pixels differ"
    if a.shape != b.shape:
        return rule, f"shape {a.shape} vs {b.shape}", False
    d = np.abs(a.astype(np.int32) - b.astype(np.int32))
    d = d.reshape(a.shape[0], a.shape[1], -1).max(axis=-1)
    n = int(np.count_nonzero(d))
    share = n / d.size
    return rule, f"{n} pixels ({share:.4%}) differ, by up to {int(d.max(initial=0))} " \
                 "grey levels", share <= IMAGE_MAX_SHARE


def _close(a: np.ndarray, b: np.ndarray) -> tuple[str, str, bool]:
    rule = f"within {POSE_TOL:g}"
    if a.shape != b.shape:
        return rule, f"shape {a.shape} vs {b.shape}", False
    err = float(np.abs(a.astype(np.float64) - b).max(initial=0.0))
    return rule, f"up to {err:.2e} apart", err <= POSE_TOL


class _Num(float):
    """A JSON float that remembers how many decimals it was written with."""

    decimals: int

    def __new__(cls, text: str):
        obj = super().__new__(cls, text)
        mant = text.lower().split("e")[0]
        obj.decimals = len(mant.split(".")[1]) if "." in mant else 0
        if "e" in text.lower():  # 1.5e-05: the exponent moves the last digit
            obj.decimals -= int(text.lower().split("e")[1])
        return obj


def _json_diffs(a, b, where: str = "") -> tuple[list[str], float]:
    """Mismatches beyond the tolerance, and the largest float difference seen."""
    if isinstance(a, dict) and isinstance(b, dict):
        if set(a) != set(b):
            return [f"{where or '/'}: keys {sorted(set(a) ^ set(b))} in one only"], 0.0
        out, worst = [], 0.0
        for k in a:
            o, w = _json_diffs(a[k], b[k], f"{where}/{k}")
            out += o
            worst = max(worst, w)
        return out, worst
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return [f"{where}: {len(a)} vs {len(b)} items"], 0.0
        out, worst = [], 0.0
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            o, w = _json_diffs(x, y, f"{where}[{i}]")
            out += o
            worst = max(worst, w)
        return out, worst
    if isinstance(a, _Num) and isinstance(b, _Num):
        # A value the writer rounded to 3-6 decimals can round the other way on another
        # CPU: one unit of that decimal. Anything else is a full-precision float.
        dec = max(a.decimals, b.decimals)
        tol = 1.01 * 10.0 ** -dec if 3 <= dec <= 6 else POSE_TOL
        err = abs(float(a) - float(b))
        return ([] if err <= tol else [f"{where}: {float(a)!r} vs {float(b)!r}"]), err
    if type(a) is not type(b) or a != b:
        return [f"{where}: {a!r} vs {b!r}"], 0.0
    return [], 0.0


def _json(a: Path, b: Path) -> tuple[str, str, bool]:
    rule = "same structure; rounded floats within one unit of their last decimal"
    try:
        ja = json.loads(a.read_text(), parse_float=_Num)
        jb = json.loads(b.read_text(), parse_float=_Num)
    except ValueError as exc:
        return rule, f"not JSON ({exc})", False
    bad, worst = _json_diffs(ja, jb)
    if bad:
        return rule, f"{len(bad)} values differ, first {bad[0]}", False
    return rule, f"floats up to {worst:.2e} apart", True


def _compare_file(rel: str, a: Path, b: Path) -> tuple[str, str, bool]:
    parts = rel.split("/")
    folder = parts[-2] if len(parts) >= 2 else ""
    if rel.endswith(".json"):
        return _json(a, b)
    if folder in ("labels", "instances"):
        return _exact(_read_image(a), _read_image(b), "every pixel identical")
    if folder == "image":
        return _image(_read_image(a), _read_image(b))
    if folder == "lidar_labels":
        return _exact(_load(a), _load(b), "identical")
    if folder == "velodyne":
        return _scan(_load(a), _load(b))
    if folder in ("odometry", "poses"):
        return _close(_load(a), _load(b))
    return "identical bytes", "bytes differ", False


def compare_data(reference, other) -> DataComparison:
    """Compare a generated data folder with a reference one by the cross-CPU rule.

    Parameters
    ----------
    reference, other : data folders in the layout :func:`~smallobs_lite.synth.generate`
        writes (``<split>/<sequence>/...``), e.g. ``data_samples/`` and a fresh
        ``python -m smallobs_lite synth --preset samples --out DIR``.

    Returns
    -------
    :class:`DataComparison`: its ``violations`` are empty when the two hold the same
    data in the sense of this module's table.
    """
    ref, oth = Path(reference).expanduser().resolve(), Path(other).expanduser().resolve()
    for p, what in ((ref, "reference"), (oth, "other")):
        if not p.is_dir():
            raise FileNotFoundError(f"{what} {p}: no such folder")
    fa, fb = _files(ref), _files(oth)
    out = DataComparison(ref, oth)
    for rel in sorted(set(fa) ^ set(fb)):
        where = "reference" if rel in fa else "other"
        out.differences.append(FileDifference(rel, "present in both", f"only in {where}",
                                              False))
    for rel in sorted(set(fa) & set(fb)):
        out.files += 1
        if fa[rel].read_bytes() == fb[rel].read_bytes():
            out.identical += 1
            continue
        rule, measure, ok = _compare_file(rel, fa[rel], fb[rel])
        out.differences.append(FileDifference(rel, rule, measure, ok))
    return out
