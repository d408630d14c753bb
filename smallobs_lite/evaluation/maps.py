"""How much of the ground truth a confidence map covers (synthetic data only).

An obstacle instance is *covered* when at least one of its pixels has confidence above
0.5. The *off-obstacle mass* is the share of the map's total confidence that lies outside
every obstacle. Used by chapters 03 (extrinsics, sigma), 04 (temporal propagation) and
05 (calibration); ground truth only scores, it never builds a map.

Explained in ``notebooks/03_confidence_maps.ipynb``.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ..data import as_sequences
from ..data.truth import DISTANCE_BANDS, bands_of, visible_instances
from ..params import MethodParams
from ..pipeline import Pipeline, run_frame

__all__ = ["COVERED_ABOVE", "covered_instances", "off_obstacle_mass", "coverage_by_band",
           "format_coverage"]


#: An instance is covered by a map when one of its pixels has more confidence than this.
COVERED_ABOVE = 0.5


def covered_instances(cmap: np.ndarray, instances: np.ndarray,
                      min_confidence: float = COVERED_ABOVE) -> set:
    """Ids of the instances (0 = none) with at least one pixel of ``cmap`` above
    ``min_confidence``."""
    cmap = np.asarray(cmap)
    inst = np.asarray(instances)
    if cmap.shape != inst.shape:
        raise ValueError(f"cmap {cmap.shape} and instances {inst.shape} differ in size")
    hot = (cmap > min_confidence) & (inst > 0)
    return set(np.unique(inst[hot]).tolist())


def off_obstacle_mass(cmap: np.ndarray, instances: np.ndarray) -> float:
    """Share of the map's confidence outside every obstacle (0 for an empty map)."""
    total = float(np.sum(cmap, dtype=np.float64))
    if total <= 0:
        return 0.0
    return float(np.sum(cmap[np.asarray(instances) == 0], dtype=np.float64)) / total


def coverage_by_band(sequences, maps: dict[str, Callable], bands=DISTANCE_BANDS,
                     min_pixels: int = 1) -> dict[str, dict]:
    """Instance coverage by distance band for several ways of building a map.

    Parameters
    ----------
    sequences : Sequences or folders with ``ground_truth/``.
    maps : name -> callable(frame, sequence) -> (H, W) confidence map.
    min_pixels : instances with fewer visible pixels are not counted.

    Returns
    -------
    name -> {"covered", "visible", "rate", "off_mass", "bands": [{"band", "visible",
    "covered", "rate"}]}.
    """
    seqs = as_sequences(sequences)
    acc = {n: {"counts": np.zeros((len(bands), 2), np.int64), "mass": []} for n in maps}
    for seq in seqs:
        for k in seq.indices:
            frame = seq.read_frame(k)
            inst, visible = visible_instances(seq, k)
            ids, counts = np.unique(inst[inst > 0], return_counts=True)
            big = {i for i, c in zip(ids.tolist(), counts.tolist(), strict=True)
                   if c >= min_pixels}
            for name, fn in maps.items():
                cmap = fn(frame, seq)
                cov = covered_instances(cmap, inst)
                acc[name]["mass"].append(off_obstacle_mass(cmap, inst))
                for i, dist in visible.items():
                    if i not in big:
                        continue
                    for b in bands_of(dist, bands):
                        acc[name]["counts"][b] += [1, i in cov]
    out = {}
    for name, a in acc.items():
        rows = [{"band": f"{lo}-{hi} m", "visible": int(v), "covered": int(c),
                 "rate": c / v if v else float("nan")}
                for (lo, hi), (v, c) in zip(bands, a["counts"].tolist(), strict=True)]
        vis = int(a["counts"][:, 0].sum())
        cov = int(a["counts"][:, 1].sum())
        out[name] = {"visible": vis, "covered": cov, "rate": cov / vis if vis else float("nan"),
                     "off_mass": float(np.mean(a["mass"])) if a["mass"] else float("nan"),
                     "bands": rows}
    return out


def format_coverage(results: dict[str, dict]) -> str:
    """Plain-text table of coverage rates by band, overall, and off-obstacle mass."""
    names = list(results)
    bands = [b["band"] for b in results[names[0]]["bands"]]
    head = f"{'map':<28}" + "".join(f"{b:>9}" for b in bands) + f"{'all':>8}{'off-mass':>10}"
    lines = [head, "-" * len(head)]
    for n in names:
        r = results[n]
        cells = "".join(f"{b['rate']:>9.2f}" if b["visible"] else f"{'-':>9}" for b in r["bands"])
        lines.append(f"{n:<28}{cells}{r['rate']:>8.2f}{r['off_mass']:>10.2f}")
    vis = "".join(f"{b['visible']:>9d}" for b in results[names[0]]["bands"])
    lines.append(f"{'(visible instances)':<28}{vis}")
    return "\n".join(lines)


def evaluate_temporal(sequences, params: MethodParams | None = None,
                      bands=DISTANCE_BANDS) -> dict[str, dict]:
    """Instance coverage and off-obstacle mass of four ways to build the map.

    ``current`` (this scan only), ``forward (odometry)`` and ``forward (true poses)`` (the
    Table 5 baseline with the noisy odometry files and with the ground-truth poses, an upper
    bound), and ``temporal aggregation`` (template matching, odometry-narrowed). The LiDAR
    stage is the label-free geometric detector; ground truth only scores. ``params``:
    :class:`~smallobs_lite.params.MethodParams` of all four (history, σ, threshold, ...).

    Returns the :func:`coverage_by_band` dictionary.

    Explained in ``notebooks/04_temporal_matching.ipynb``.
    """
    prm = params if params is not None else MethodParams()
    seqs = as_sequences(sequences)
    pipes = {"current scan only": Pipeline("current", prm),
             "forward (odometry)": Pipeline("forward", prm),
             "forward (true poses)": Pipeline("forward", prm, poses="true"),
             "temporal aggregation": Pipeline("aggregation", prm)}
    # The four share each frame's LiDAR stage (same calibration and parameters): computed
    # once per frame, held here for the frame being scored only.
    last: dict = {}

    def shared(pipe):
        def build(frame, seq):
            key = (seq.path, frame.index)
            if key not in last:
                last.clear()
                last[key] = run_frame(frame, seq.calibration, prm)
            return pipe.run(frame, seq, lidar=last[key]).map
        return build

    return coverage_by_band(seqs, {name: shared(p) for name, p in pipes.items()}, bands)
