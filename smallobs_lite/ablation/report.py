"""Reading an ablation record: paired intervals over seeds and obstacles, the curves'
thresholds, and the markdown tables of ``ablation.md`` (:func:`format_tables`).

Explained in ``notebooks/07_evaluation_and_ablations.ipynb``.
"""

from __future__ import annotations

import re

import numpy as np

from .settings import METRICS, PAPER, TABLES, AblationSettings, unpack_bits

__all__ = ["SUBSETS", "row_interval", "curve_thresholds", "CURVE_LEVELS", "format_tables",
           "seed_std"]

#: The instance subsets of the record's interval tables: name -> (label, selector on an
#: instance record). "in range" is the headline's.
SUBSETS = {
    "in range": ("within the LiDAR's reach", lambda i: i.get("in_range", True)),
    "beyond": ("beyond it", lambda i: i.get("in_range", True) is False),
    "covered": ("in range, covered by the map", lambda i: i.get("in_range", True)
                and i["covered"] is True),
    "uncovered": ("in range, not covered", lambda i: i.get("in_range", True)
                  and i["covered"] is False),
    "camouflaged": ("in range, camouflaged", lambda i: i.get("in_range", True)
                    and i.get("camouflaged") is True),
    "visible": ("in range, not camouflaged", lambda i: i.get("in_range", True)
                and i.get("camouflaged") is False),
    "all": ("every instance", lambda i: True),
}


def _detections(record: dict, config: str, threshold=None,
                seeds=None) -> np.ndarray | None:
    """(seeds, instances) detections of a row at its operating point, or at ``threshold``
    per seed (a list, one threshold each) from the curve's stored detections; ``seeds``:
    only the runs of these seeds, in this order."""
    runs = record["results"][config]["runs"]
    if not runs or "instance_detected" not in runs[0]:
        return None
    if threshold is not None:
        n = len(runs[0]["instance_detected"])
        rows = [unpack_bits(r["detected_at"][f"{t:g}"], n) for r, t in
                zip(runs, threshold, strict=True)]
    else:
        rows = [r["instance_detected"] for r in runs]
    if seeds is not None:
        by_seed = {r.get("seed", k): row for k, (r, row) in enumerate(zip(runs, rows,
                                                                          strict=True))}
        rows = [by_seed[sd] for sd in seeds]
    return np.array(rows, dtype=np.float64)


def _seeds(record: dict, config: str) -> list:
    """The seeds of a row's runs (their positions for records without seed numbers)."""
    return [r.get("seed", k) for k, r in enumerate(record["results"][config]["runs"])]


def row_interval(record: dict, config: str, subset: str = "in range",
                 minus: str | None = None, resamples: int = 2000, threshold=None
                 ) -> tuple[float, float, float]:
    """IDR of a row (mean over its seeds) on the test instances of ``subset`` (a key of
    :data:`SUBSETS`), with a 95 % hierarchical bootstrap interval over seeds and physical
    obstacles (:func:`~smallobs_lite.evaluation.segmentation.bootstrap_seeds_obstacles`);
    with ``minus``, the paired difference to another row over the seeds both rows trained
    (the same seeds and obstacles resampled for both). ``threshold`` : one threshold per
    seed, to read the row on its curve instead of at its operating point. Returns
    (estimate, low, high); NaN without the records.

    Explained in ``notebooks/07_evaluation_and_ablations.ipynb``.
    """
    from ..evaluation.segmentation import bootstrap_seeds_obstacles

    nan = (float("nan"),) * 3
    inst = record.get("instances") or []
    if subset not in SUBSETS:
        raise ValueError(f"subset: expected one of {list(SUBSETS)}, got {subset!r}")
    # A paired difference pairs the networks of one seed (they start from the same RGB
    # network): only the seeds both rows trained, e.g. a Table 4 row's 2 of Table 1's 5.
    common = None
    if minus:
        common = [sd for sd in _seeds(record, config) if sd in set(_seeds(record, minus))]
        if not common:
            return nan
    a = _detections(record, config, threshold, seeds=common if threshold is None else None)
    if threshold is not None and common is not None:
        keep = [_seeds(record, config).index(sd) for sd in common]
        a = a[keep]
    b = _detections(record, minus, seeds=common) if minus else None
    if a is None or not inst or (minus and b is None) or inst[0].get("key") is None:
        return nan
    sel = np.array([bool(SUBSETS[subset][1](i)) for i in inst])
    if not sel.any():
        return nan
    keys = [tuple(i["key"]) for i, s_ in zip(inst, sel, strict=True) if s_]
    return bootstrap_seeds_obstacles(a[:, sel], keys, None if b is None else b[:, sel],
                                     resamples)


#: False components per frame at which the record reads every row's curve.
CURVE_LEVELS = (0.25, 0.5, 1.0, 2.0, 4.0)


def curve_thresholds(record: dict, config: str, level: float) -> list[float] | None:
    """Per seed, the threshold of the row's curve with the highest in-range IDR within
    ``level`` false components per frame (None when a seed's curve never gets there)."""
    out = []
    for r in record["results"][config]["runs"]:
        ok = [c for c in r.get("curve", []) if c["false_per_frame"] <= level]
        if not ok:
            return None
        out.append(max(ok, key=lambda c: (np.nan_to_num(c["idr"]), c["threshold"]))["threshold"])
    return out


def seed_std(values) -> float:
    """The sample standard deviation (n - 1 in the denominator) of the finite values, as
    the spread of a metric over seeds; NaN where fewer than two seeds have a value (one
    seed has no spread). Records keep the values; what they stored as "std" before this
    was the population deviation, smaller by sqrt((n - 1) / n)."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    return float(np.std(v, ddof=1)) if len(v) >= 2 else float("nan")


def _pm(entry: dict, k: str) -> str:
    m = entry[k]["mean"]
    sd = seed_std(entry[k]["values"]) if "values" in entry[k] else entry[k]["std"]
    if not np.isfinite(m):
        return "–"
    return f"{m:.3f}" if not np.isfinite(sd) else f"{m:.3f} ± {sd:.3f}"


def _train_settings(s: dict) -> dict:
    """The training settings of a record (nested since the parameter classes; records made
    before them kept them at the top level)."""
    return s.get("train", s)


def _command(s: dict) -> str:
    cmd = f"python -m smallobs_lite ablate --seeds {s['seeds']}"
    if s.get("table1_seeds"):
        cmd += f" --table1-seeds {s['table1_seeds']}"
    d = AblationSettings()
    t = _train_settings(s)
    if "base" in s and s["base"] is None:
        cmd += " --from-scratch"
    elif (s.get("base") or {}).get("iters", d.base.iters) != d.base.iters:
        cmd += f" --base-iters {s['base']['iters']}"
    for key, flag in (("iters", "--iters"), ("eval_every", "--eval-every")):
        if t.get(key) != getattr(d.train, key):
            cmd += f" {flag} {t[key]}"
    # Always when recorded: the default is the machine's core count, and another count
    # trains other networks. A record made before the field trained on torch's default
    # count of its machine, which it does not say (format_tables notes it).
    if t.get("threads") is not None:
        cmd += f" --threads {t['threads']}"
    if s.get("calibration", "per-sequence") != d.calibration:
        cmd += f" --calibration {s.get('calibration', 'per-sequence')}"
    for key, flag in (("calib_frames", "--calib-frames"), ("max_frames", "--max-frames")):
        if s.get(key) != getattr(d, key):
            cmd += f" {flag} {s[key]}"
    if list(s.get("configs", [])) != list(d.configs):
        cmd += f" --configs {','.join(s['configs'])}"
    return cmd


def _ci(t: tuple) -> str:
    est, lo, hi = t
    return "–" if not np.isfinite(est) else f"{est:.3f} [{lo:.3f}, {hi:.3f}]"


def _interval_tables(record: dict) -> list[str]:
    """IDR with intervals over obstacles, split by LiDAR-map coverage, paired differences
    to the image-only row, and IDR by distance band."""
    res = record["results"]
    inst = record.get("instances") or []
    if not inst or inst[0].get("key") is None:
        return []
    n_cov = sum(1 for i in inst if i["covered"])
    n_obst = len({tuple(i["key"]) for i in inst})
    lines = ["## IDR with 95 % intervals over physical obstacles", "",
             f"{len(inst)} test instance-frames of {n_obst} physical obstacles; "
             f"{n_cov} of them covered by the Image + CM row's LiDAR map (a pixel above "
             "0.5). Intervals: hierarchical bootstrap over the seeds (their networks are a "
             "sample of what the recipe trains) and the physical obstacles (an obstacle's "
             "frames are resampled together).", "",
             "| row | IDR, all | IDR, covered | IDR, not covered |", "|---|---|---|---|"]
    for c in res:
        lines.append(f"| {c} | " + " | ".join(_ci(row_interval(record, c, sub))
                                              for sub in ("all", "covered", "uncovered"))
                     + " |")
    if "rgb" in res:
        lines += ["", "Paired difference to the Image row (the same obstacles and seeds):", "",
                  "| row − Image | all | covered | not covered |", "|---|---|---|---|"]
        for c in res:
            if c != "rgb":
                lines.append(f"| {c} | " + " | ".join(
                    _ci(row_interval(record, c, sub, minus="rgb"))
                    for sub in ("all", "covered", "uncovered")) + " |")
    bands, n, rows = _band_rows(res, "idr")
    if bands:
        lines += ["", "## IDR by distance band (mean over seeds)", "",
                  "| row | " + " | ".join(f"{b} ({k})" for b, k in zip(bands, n, strict=True))
                  + " |", "|---|" + "---|" * len(bands)] + rows
    _, _, pdr_rows = _band_rows(res, "pdr")
    if bands and pdr_rows:
        lines += ["", "## PDR by distance band (mean over seeds)", "",
                  "| row | " + " | ".join(bands) + " |", "|---|" + "---|" * len(bands)] + pdr_rows
    if bands:
        lines += ["", "iFDR and mIoU have no distance band: a false blob has no ground-truth "
                  "distance, and the IoU counts pixels per class."]
    return lines + [""]


def _base_line(s: dict) -> str:
    base = s.get("base")
    if not base:
        return "from scratch, " if "base" in s else ""
    return (f"each seed's RGB network {base['iters']} iterations from scratch, then per row "
            "fine-tuned ")


def _band_rows(res: dict, key: str):
    """(bands, instances per band, table rows) of one per-band metric, mean over seeds;
    rows whose runs lack the metric are left out (records made before it existed)."""
    bands, n, rows = None, None, []
    for c, e in res.items():
        per = [r.get("idr_by_band") for r in e["runs"] if r.get("idr_by_band")]
        if not per or not all(key in b for b in per[0]):
            continue
        bands = [b["band"] for b in per[0]]
        n = [b["instances"] for b in per[0]]
        vals = np.nanmean([[b[key] for b in p] for p in per], axis=0)
        rows.append(f"| {c} | " + " | ".join("–" if not np.isfinite(v) else f"{v:.2f}"
                                            for v in vals) + " |")
    return bands, n, rows


def _share(share: float) -> str:
    return "uniform crops" if not share else f"{share:.0%} of the crops on an obstacle"


def _instances_line(record: dict) -> str:
    inst = record.get("instances") or []
    keys = {tuple(i["key"]) for i in inst if i.get("key") is not None}
    if not inst:
        return ""
    return (f"The scored frames hold {len(inst)} obstacle instance-frames of "
            f"{len(keys)} distinct physical obstacles. " if keys else
            f"The scored frames hold {len(inst)} obstacle instance-frames. ")


def _calibration_line(s: dict) -> str:
    if s.get("calibration", "per-sequence") == "pooled":
        return (f"the extrinsics refined once on {s['calib_frames']} labelled frames of each "
                "training sequence, pooled; every test frame scored")
    return (f"each test sequence's first {s['calib_frames']} labelled frames calibrate its "
            "extrinsics and are never scored")


def _seeds_line(s: dict) -> str:
    t1 = s.get("table1_seeds")
    if t1 and t1 > s["seeds"]:
        return f"{t1} seeds for Table 1's rows and {s['seeds']} for the others"
    return f"{s['seeds']} seed(s)"


def _at_point(record: dict) -> bool:
    """True for a record scored at operating points (the others: at the arg-max)."""
    runs = next(iter(record["results"].values()))["runs"]
    return bool(runs) and "operating_point" in runs[0]


def _point_intro(record: dict) -> str:
    from ..evaluation.operating import MIN_PRECISION

    s = record["settings"]
    t = _train_settings(s)
    inst = record.get("instances") or []
    n_in = sum(1 for i in inst if i.get("in_range", True))
    reach = s.get("method", {}).get("lidar", {}).get("max_range", 60.0)
    return (f"Every row is scored at its **operating point**, chosen on the validation "
            f"split by the same rule for all: the obstacle threshold (softmax, logits "
            f"upsampled bilinearly to full resolution) and the minimum component size "
            f"with the highest validation IDR within {t.get('budget', 2.0):g} false "
            f"obstacle component(s) per frame; a predicted component counts as a detection "
            f"when at least {MIN_PRECISION:.0%} of it lies on obstacles. IDR, false "
            f"components per frame, "
            f"PDR and mIoU are read there; iFDR is the paper's (components touching no "
            f"obstacle). The headline counts the {n_in} test instance-frames within the "
            f"LiDAR's {reach:g} m reach; the {len(inst) - n_in} beyond it have their own "
            f"column. Intervals: 95 %, hierarchical bootstrap over seeds and physical "
            f"obstacles.")


_POINT_METRICS = ("idr", "false_per_frame", "ifdr", "pdr", "miou", "idr_beyond")


def _on_seeds(entry: dict, seeds: set) -> dict:
    """A result row's metrics over only the runs of ``seeds`` (mean and std as in the row)."""
    runs = [r for r in entry["runs"] if r.get("seed") in seeds]
    out = dict(entry)
    for k in _POINT_METRICS:
        v = np.array([r.get(k, np.nan) for r in runs], dtype=float)
        ok = v[np.isfinite(v)]  # as the row's own summary: a run without the metric is left out
        out[k] = {"mean": float(np.mean(ok)) if len(ok) else float("nan"),
                  "std": seed_std(ok),
                  "values": v.tolist()}
    return out


def _point_rows(res: dict, rows: list, seeds: set | None = None) -> list[str]:
    """One table's rows; with ``seeds``, every row read on those seeds only (a row of one
    seed has no spread, and shows none)."""
    out = ["| method | IDR | false / frame | iFDR | PDR | mIoU | IDR beyond reach | "
           "paper IDR / iFDR / PDR / mIoU |", "|---|---|---|---|---|---|---|---|"]
    for lab, c in rows:
        paper = " / ".join("–" if v is None else f"{v:g}" for v in PAPER[c])
        sigma = res[c].get("params", {}).get("confidence", {}).get("sigma")
        if sigma is not None and "σ" in lab:
            lab = re.sub(r"σ [0-9.]+", f"σ {sigma:g}", lab)
        entry = res[c] if seeds is None else _on_seeds(res[c], seeds)
        cells = [_pm(entry, k) for k in _POINT_METRICS]  # one seed: no spread, no ±
        out.append(f"| {lab} | " + " | ".join(cells) + f" | {paper} |")
    return out


def _point_tables(record: dict) -> list[str]:
    """Intervals by subset, paired differences, the curves, bands, operating points and
    the arg-max scores of the same networks (what the earlier protocol reported)."""
    res = record["results"]
    inst = record.get("instances") or []
    lines: list[str] = []
    if inst and inst[0].get("key") is not None:
        subs = [k for k in SUBSETS if k != "all"]
        lines += ["## IDR with 95 % intervals (seeds and physical obstacles)", "",
                  "| row | " + " | ".join(
                      f"{SUBSETS[k][0]} ({sum(1 for i in inst if SUBSETS[k][1](i))})"
                      for k in subs) + " |", "|---|" + "---|" * len(subs)]
        for c in res:
            lines.append(f"| {c} | " + " | ".join(_ci(row_interval(record, c, k))
                                                  for k in subs) + " |")
        if "rgb" in res:
            lines += ["", "Paired difference to the Image row (the same seeds and obstacles "
                      "resampled for both):", "",
                      "| row − Image | " + " | ".join(SUBSETS[k][0] for k in subs) + " |",
                      "|---|" + "---|" * len(subs)]
            for c in res:
                if c != "rgb":
                    lines.append(f"| {c} | " + " | ".join(
                        _ci(row_interval(record, c, k, minus="rgb")) for k in subs) + " |")
        table1 = [c for _, c in TABLES["Table 1 (inputs)"] if c in res]
        lines += ["", "## The curves: IDR within a false-component budget", "",
                  "Each network's threshold swept at its minimum component size (test "
                  "split, in-range instances): the IDR of the best threshold within each "
                  "budget, mean over seeds [95 % interval]. Figure: `froc.png`.", "",
                  "| row | " + " | ".join(f"≤ {v:g} / frame" for v in CURVE_LEVELS) + " |",
                  "|---|" + "---|" * len(CURVE_LEVELS)]
        for c in table1 + [c for c in res if c not in table1]:
            cells = []
            for v in CURVE_LEVELS:
                th = curve_thresholds(record, c, v)
                cells.append("–" if th is None else _ci(row_interval(record, c,
                                                                     threshold=th)))
            lines.append(f"| {c} | " + " | ".join(cells) + " |")
    bands, n, rows = _band_rows(res, "idr")
    if bands:
        lines += ["", "## IDR by distance band (mean over seeds)", "",
                  "| row | " + " | ".join(f"{b} ({k})" for b, k in zip(bands, n, strict=True))
                  + " |", "|---|" + "---|" * len(bands)] + rows
        rest = len(record.get("instances") or []) - sum(n)
        if rest > 0:
            lines += ["", f"{rest} instance-frame(s) beyond {bands[-1].split('-')[-1]} lie in "
                      "no band."]
    lines += ["", "## Operating points (chosen on validation; mean over seeds)", "",
              "| row | threshold | min component px | val IDR | val false / frame |",
              "|---|---|---|---|---|"]
    for c, e in res.items():
        pts = [r["operating_point"] for r in e["runs"]]
        lines.append(f"| {c} | " + " | ".join(
            f"{np.mean([p_[k] for p_ in pts]):.{d}f}" for k, d in
            (("threshold", 2), ("min_pixels", 0), ("val_idr", 3),
             ("val_false_per_frame", 2))) + " |")
    lines += ["", "## The same networks at their arg-max (the earlier protocol)", "",
              "Every instance, detected when at least 20 % of its own pixels are predicted "
              "obstacle (the course's reading of the paper's 20 % rule, chapter 07), "
              "predictions upsampled nearest: what the record reported before it scored at "
              "operating points.", "",
              "| row | IDR | iFDR | PDR | mIoU |", "|---|---|---|---|---|"]
    for c, e in res.items():
        am = [r["argmax"] for r in e["runs"]]
        lines.append(f"| {c} | " + " | ".join(
            _pm({k: {"mean": float(np.mean([a[k] for a in am])),
                     "values": [a[k] for a in am]}}, k)
            for k in METRICS) + " |")
    return lines + [""]


def format_tables(record: dict) -> str:
    """The markdown tables (mean ± sample std over seeds, the paper's numbers beside)."""
    res = record["results"]
    lines = _header(record)
    point = _at_point(record)
    if point:
        lines += [_point_intro(record), ""]
    for title, rows in TABLES.items():
        rows = [(lab, c) for lab, c in rows if c in res]
        if rows:
            lines += (_point_section if point else _mean_section)(title, rows, res)
    lines += _point_tables(record) if point else _interval_tables(record)
    lines += _extrinsics_section(record)
    t = record.get("timing", {})
    if "total_s" in t:
        lines += [f"Whole run: {t['total_s'] / 60:.1f} min on {record['machine']['platform']}.",
                  ""]
    return "\n".join(lines)


def _spread_line(record: dict) -> str:
    """What the ± is: the sample std, computed from the per-seed values; a record made
    before they were stored prints the std it stored (the population one)."""
    legacy = any(isinstance(v, dict) and "std" in v and "values" not in v
                 for e in record["results"].values() for v in e.values())
    return "std (as recorded: population, n)" if legacy else "sample std (n − 1)"


def _header(record: dict) -> list[str]:
    """The title and what made the run: seeds, test frames, training, command, commit."""
    s = record["settings"]
    t = _train_settings(s)
    return ["# Ablations on the synthetic course data", "",
            f"Mean ± {_spread_line(record)} over {_seeds_line(s)}; "
            f"{record['test_frames_scored']} test frames scored at full resolution "
            f"({_calibration_line(s)}). Training: "
            f"{_base_line(s)}{t['iters']} iterations of {t['batch']} crops "
            f"{tuple(t['crop'] or ())} at 1/"
            f"{t['factor']} resolution ({_share(t.get('obstacle_share', 0.5))}, class "
            f"weights {t.get('weighting', 'log')}), model selection on the validation split "
            f"({t['select']}). {_instances_line(record)}Paper: DeepLabV3+ on the real "
            "dataset.", "",
            f"Made by `{_command(s)}`" + (f" at commit {record['code']}"
                                            if record.get("code") else "")
            + ("" if t.get("threads") is not None else
               " (its torch thread count was not recorded: torch's default on the machine "
               "that made it)") + ".", ""]


def _point_section(title: str, rows: list, res: dict) -> list[str]:
    """One table at the operating point; rows of different seed counts are read on the
    seeds every row trained."""
    counts = sorted({len(res[c]["runs"]) for _, c in rows})
    shared = None
    if len(counts) > 1:
        # A mean over five seeds beside one seed's value would compare seeds, not
        # rows: every row is read on the seeds all of them trained.
        shared = set.intersection(*({r.get("seed") for r in res[c]["runs"]}
                                    for _, c in rows)) or None
    lines = [f"## {title}", ""] + _point_rows(res, rows, shared) + [""]
    if shared is None and len(counts) > 1:
        lines += ["Rows here trained no seed in common: each is its own mean, and "
                  "they are not compared row by row.", ""]
    if shared is not None:
        more = [(lab, c) for lab, c in rows if len(res[c]["runs"]) > len(shared)]
        names = ", ".join(sorted(str(x) for x in shared))
        lines += [f"Every row here is read on seed{'s' * (len(shared) > 1)} {names}, "
                  + ("the one seed" if len(shared) == 1 else "the seeds")
                  + " every row trained"
                  + "".join(f"; {lab} over its {len(res[c]['runs'])} seeds: IDR "
                            f"{_pm(res[c], 'idr')} (Table 1)" for lab, c in more)
                  + ". Compare rows by the paired differences below, taken over "
                  "the seeds both rows trained.", ""]
    return lines


def _mean_section(title: str, rows: list, res: dict) -> list[str]:
    """One table of a record without an operating point: mean ± sample std of each
    metric."""
    lines = [f"## {title}", "",
             "| method | IDR | iFDR | PDR | mIoU | paper IDR / iFDR / PDR / mIoU |",
             "|---|---|---|---|---|---|"]
    for lab, c in rows:
        paper = " / ".join("–" if v is None else f"{v:g}" for v in PAPER[c])
        sigma = res[c].get("params", {}).get("confidence", {}).get("sigma")
        if sigma is not None and "σ" in lab:  # the sigma the row really used
            lab = re.sub(r"σ [0-9.]+", f"σ {sigma:g}", lab)
        lines.append(f"| {lab} | " + " | ".join(_pm(res[c], k) for k in METRICS) +
                     f" | {paper} |")
    return lines + [""]


def _extrinsics_section(record: dict) -> list[str]:
    """The refined extrinsics against the true ones, where they are known."""
    s = record["settings"]
    ext = record.get("extrinsics", {})
    errs = [(e["error_before"], e["error_after"]) for e in ext.values() if "error_after" in e]
    pooled = next((e["pooled"] for e in ext.values() if "pooled" in e), None)
    if pooled is not None and "axis_error_after" in pooled:
        b, a = pooled["axis_error_before"], pooled["axis_error_after"]
        return ["## Extrinsics of the rig (true ones known: synthetic)", "",
                f"One refinement on {pooled['frames']} training frames "
                f"({pooled['samples']} samples, from the coarse extrinsics; road-edge "
                f"weight {s.get('refine', {}).get('edge', 0):g}):", "",
                "| | pitch ° | yaw ° | roll ° | x cm | y cm | z cm |",
                "|---|---|---|---|---|---|---|",
                "| coarse | " + " | ".join(f"{v:.3f}" if i < 3 else f"{v:.2f}"
                                           for i, v in enumerate(b)) + " |",
                "| refined | " + " | ".join(f"{v:.3f}" if i < 3 else f"{v:.2f}"
                                            for i, v in enumerate(a)) + " |", ""]
    if errs:
        b = np.array([e[0] for e in errs])
        a = np.array([e[1] for e in errs])
        return ["## Extrinsics of the sequences (true ones known: synthetic)", "",
                f"Median rotation error {np.median(b[:, 0]):.2f}° coarse -> "
                f"{np.median(a[:, 0]):.2f}° refined; translation {np.median(b[:, 1]):.1f} "
                f"-> {np.median(a[:, 1]):.1f} cm ({len(errs)} sequences).", ""]
    return []
