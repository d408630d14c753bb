"""The parameter classes: one default each, validation naming the field, round trips, and
overrides that are checked."""

from __future__ import annotations

import json

import numpy as np
import pytest

import smallobs_lite as sol
from smallobs_lite.data.paths import sample_sequence
from smallobs_lite.lidar.breakpoints import detect_breakpoints, ring_scan
from smallobs_lite.lidar.segments import obstacle_segments
from smallobs_lite.params import describe

ALL = (sol.LidarParams, sol.ConfidenceParams, sol.TemporalParams, sol.RefineParams,
       sol.TrainParams, sol.MethodParams)


@pytest.mark.parametrize("cls", ALL, ids=lambda c: c.__name__)
def test_round_trip_through_json(cls):
    p = cls()
    back = cls.from_dict(json.loads(json.dumps(p.to_dict())))
    assert back == p
    with pytest.raises(ValueError, match="unknown"):
        cls.from_dict({**p.to_dict(), "no_such_field": 1}, "test.json")
    with pytest.raises(TypeError, match="unknown parameter"):
        p.replace(no_such_field=1)


@pytest.mark.parametrize("cls, field, bad", [
    (sol.LidarParams, "d_th", 0.0), (sol.LidarParams, "road", "sidewalk"),
    (sol.LidarParams, "theta_deg", 20.0), (sol.LidarParams, "curb_height", (0.3, 0.1)),
    (sol.ConfidenceParams, "sigma", -1.0), (sol.ConfidenceParams, "combine", "mean"),
    (sol.TemporalParams, "threshold", 1.5), (sol.TemporalParams, "history", -1),
    (sol.RefineParams, "loss", "median"), (sol.RefineParams, "batch", 0),
    (sol.TrainParams, "crop", (4, 4)), (sol.TrainParams, "select", "miou"),
])
def test_a_bad_value_names_its_field(cls, field, bad):
    with pytest.raises(ValueError, match=f"{cls.stage}.{field}"):
        cls(**{field: bad})
    with pytest.raises(ValueError, match=f"{field}"):
        cls.from_dict({field: bad}, "run.json")


def test_nested_method_params_and_the_file_name_in_errors():
    m = sol.MethodParams.from_dict({"confidence": {"sigma": 7}})
    assert m.confidence.sigma == 7 and m.lidar == sol.LidarParams()
    with pytest.raises(ValueError, match=r"ckpt\.json.*confidence.*unknown"):
        sol.MethodParams.from_dict({"confidence": {"sgima": 7}}, "ckpt.json")
    assert "lidar.d_th" in describe(sol.MethodParams()) and "§III-B" in describe(sol.LidarParams())


def test_stage_overrides_are_the_fields():
    seq = sample_sequence("test", 0)
    pts = seq.read_points(seq.indices[8])
    np.testing.assert_array_equal(detect_breakpoints(pts, d_th=0.25),
                                  detect_breakpoints(pts, sol.LidarParams(d_th=0.25)))
    with pytest.raises(TypeError, match="unknown parameter.*'dth'"):
        ring_scan(pts, dth=0.3)
    with pytest.raises(TypeError, match="expected a LidarParams"):
        ring_scan(pts, sol.ConfidenceParams())


def test_a_precomputed_ring_scan_made_with_other_parameters_is_refused():
    """The old obstacle_segments silently ignored d_th and theta when given rs=."""
    seq = sample_sequence("test", 0)
    pts = seq.read_points(seq.indices[8])
    rs = ring_scan(pts, d_th=0.4)
    road = np.ones(len(pts), bool)
    obstacle_segments(pts, rs=rs, road=road, plane=None)  # same parameters: accepted
    with pytest.raises(ValueError, match="rs: this ring scan was made with d_th=0.4.*d_th=0.2"):
        obstacle_segments(pts, rs=rs, road=road, plane=None, d_th=0.2)


def test_defaults_are_written_once():
    """No stage signature in the package retypes a default of the parameter classes as a
    literal (the exercises' own stubs excepted: they are the student's signatures)."""
    import ast
    from pathlib import Path

    names = {"sigma", "d_th", "history", "threshold", "max_span_deg", "theta_deg",
             "eval_every", "max_range", "max_height", "gap_factor", "half", "distance",
             "min_height", "epochs", "lr", "width", "val_fraction", "widths",
             "conv1d_epochs"}
    root = Path(sol.__file__).parent
    found = []
    for f in root.rglob("*.py"):
        if f.stem == "exercises" or "exercises" in f.parts or f.name == "params.py":
            continue
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.FunctionDef):
                a = node.args
                pos = a.posonlyargs + a.args
                pairs = list(zip(pos[len(pos) - len(a.defaults):], a.defaults, strict=True))
                pairs += [(k, d) for k, d in zip(a.kwonlyargs, a.kw_defaults, strict=True)
                          if d is not None]
                found += [f"{f.relative_to(root)}:{node.name}({k.arg}={d.value!r})"
                          for k, d in pairs if k.arg in names and isinstance(d, ast.Constant)
                          and d.value is not None]
            # dataclass fields (Conv1DDetector.max_range, AblationSettings.conv1d_epochs)
            if isinstance(node, ast.ClassDef):
                found += [f"{f.relative_to(root)}:{node.name}.{st.target.id}={st.value.value!r}"
                          for st in node.body if isinstance(st, ast.AnnAssign)
                          and isinstance(st.target, ast.Name) and st.target.id in names
                          and isinstance(st.value, ast.Constant)
                          and st.value.value is not None]
    # The sensor's datasheet range (100 m), not the detector's max_range.
    assert not [x for x in found if x != "synth/sensors.py:VLP16.max_range=100.0"], found
