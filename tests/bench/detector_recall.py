"""Recall of the LiDAR detector on *hittable* obstacles (>= 1 return on them), by
distance band, for the paper's rule and the options where the paper is silent:

    python tests/bench/detector_recall.py [--split train]

Rows: the paper's rule (2 deg spread, road walked from straight ahead), a width rule in
metres beside the 2 deg (near obstacles span more than 2 deg), the widest-asphalt road
start, both, and the geometric detector with the ORACLE road (labels) as a ceiling. Scored
on the course data's training split by default: every frame of it is labelled (the oracle
needs the labels), and the test split stays for the tables.
"""

from __future__ import annotations

import argparse

from smallobs_lite.data import load_split
from smallobs_lite.evaluation.lidar import evaluate_lidar, format_lidar_table
from smallobs_lite.params import LidarParams, MethodParams
from smallobs_lite.synth.course import course_data

# Each row states every field it sets: the package's default road start is "widest", so
# the paper's row must ask for "ahead" itself.
VARIANTS = {
    "paper (2 deg, ahead)": {"road_start": "ahead"},
    "+ width <= 0.6 m": {"road_start": "ahead", "max_width_m": 0.6},
    "+ widest road start": {"road_start": "widest"},
    "+ both": {"road_start": "widest", "max_width_m": 0.6},
}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--split", default="train", choices=("train", "val", "test"))
    args = ap.parse_args()
    seqs = load_split(course_data(progress=False), args.split)
    det = {name: MethodParams(lidar=LidarParams().replace(**kw))
           for name, kw in VARIANTS.items()}
    det["paper rule, ORACLE road"] = MethodParams(lidar=LidarParams(road="labels"))
    print(format_lidar_table(evaluate_lidar(seqs, det)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
