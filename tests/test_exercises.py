"""Exercises: references pass, stubs are "not attempted", typical mistakes are recognised,
and the reference solutions agree with the package's own implementations."""

from __future__ import annotations

import ast
import inspect
import json
import sys
from pathlib import Path

import nbformat
import numpy as np
import pytest

from smallobs_lite.course import exercises as ex
from smallobs_lite.data.paths import REPO_ROOT

NAMES = list(ex.EXERCISES)


def _stub_function(name):
    ns: dict = {}
    exec(ex.stub(name), {"np": np}, ns)  # noqa: S102 - our own stub text
    return ns[name]


def _notebook_namespace(stem):
    """The solution cells of notebook ``stem`` run in order in a fresh ``__main__``, as
    the teacher notebook runs them (``solution(name)`` is the cells' source)."""
    ns: dict = {"__name__": "__main__", "np": np}
    for name in ex.exercise_names(stem):
        exec(inspect.getsource(ex.EXERCISES[name].reference), ns)  # noqa: S102 - our own
    return ns


@pytest.mark.parametrize("name", NAMES)
def test_reference_solution_as_a_notebook_cell_passes(name):
    fn = _notebook_namespace(ex.EXERCISES[name].notebook)[name]
    assert fn.__module__ == "__main__"
    r = ex.check(name, fn)
    assert r.status == "correct" and r.passed, r


@pytest.mark.parametrize("name", NAMES)
def test_the_reference_functions_themselves_are_refused(name):
    """A student who imports the reference (or skips the cell) has not attempted it."""
    r = ex.check(name, ex.EXERCISES[name].reference)
    assert r.status == "not attempted", r
    assert "write your own function" in r.message
    assert f"smallobs_lite.course.exercises.ch{ex.EXERCISES[name].notebook[:2]}_" in r.message
    assert ex.check(name, getattr(ex, name)).status == "not attempted"


def test_package_functions_of_the_same_name_are_refused():
    """Notebooks 02 and 06 import these under the exercises' names before the exercise."""
    import functools

    from smallobs_lite.lidar.breakpoints import predict_range
    from smallobs_lite.segmenter.model import class_weights

    for name, fn in (("predict_range", predict_range), ("class_weights", class_weights),
                     ("predict_range", functools.partial(predict_range))):
        r = ex.check(name, fn)
        assert r.status == "not attempted", (name, r)
        assert "write your own function" in r.message and "package's own" in r.message
        assert "smallobs_lite." in r.message
    assert ex.check_predict_range(predict_range).status == "not attempted"
    assert ex.check_class_weights(class_weights).status == "not attempted"


@pytest.mark.parametrize("name", NAMES)
def test_stub_is_not_attempted(name):
    r = ex.check(name, _stub_function(name))
    assert r.status == "not attempted", r
    assert "NotImplementedError" in r.message


@pytest.mark.parametrize("name", NAMES)
def test_typical_mistakes_are_caught_and_named(name):
    e = ex.EXERCISES[name]
    assert e.mistakes, f"{name} has no typical mistake to recognise"
    for wrong, message in e.mistakes:
        r = ex.check(name, wrong)
        assert r.status == "wrong", (wrong.__name__, r)
        assert r.message == message, (wrong.__name__, r.message)


@pytest.mark.parametrize("name", NAMES)
def test_wrong_answer_does_not_reveal_the_expected_value(name):
    e = ex.EXERCISES[name]

    def off(*args):
        out = e.reference(*args)
        if out is None:
            return (0, 0)
        if isinstance(out, tuple):
            return tuple(np.asarray(o, dtype=np.float64) + 0.25 for o in out)
        return np.asarray(out, dtype=np.float64) + 0.25

    r = ex.check(name, off)
    assert r.status == "wrong"
    assert r.message.startswith("wrong on ")
    for _, args in e.cases:
        out = e.reference(*args)
        if out is not None and not isinstance(out, tuple) and np.ndim(out) == 0 and \
                np.isfinite(out):
            assert f"{float(out):.3f}" not in r.message


def test_other_exceptions_and_non_functions_are_wrong():
    def broken(d_i, d_next, theta):
        raise ZeroDivisionError("oops")

    r = ex.check_predict_range(broken)
    assert r.status == "wrong" and "ZeroDivisionError" in r.message and "wall" in r.message
    assert ex.check("ncc", 3).status == "wrong"
    with pytest.raises(KeyError, match="unknown 'nope'"):
        ex.check("nope", len)


def test_hint_and_solution_print(capsys):
    assert "sinusoid" in ex.hint("predict_range")
    src = ex.solution("rodrigues")
    assert src.startswith("def rodrigues") and "def rodrigues" in capsys.readouterr().out


@pytest.mark.parametrize("name", NAMES)
def test_every_exercise_has_an_explicit_checker(name):
    """``check_<name>`` is a plain ``def`` at module level of the exercise's chapter module
    (not generated, not in ``core``), exported by the package and listed in ``__all__``."""
    fn = getattr(ex, f"check_{name}")
    assert inspect.isfunction(fn) and fn.__qualname__ == fn.__name__ == f"check_{name}"
    chapter = sys.modules[fn.__module__]
    assert fn.__module__ != ex.core.__name__
    assert fn.__module__.startswith(f"{ex.__name__}.ch{ex.EXERCISES[name].notebook[:2]}_")
    assert ex.EXERCISES[name].reference.__module__ == fn.__module__
    assert getattr(chapter, f"check_{name}") is fn
    assert inspect.getsourcefile(fn) == chapter.__file__
    tree = ast.parse(Path(chapter.__file__).read_text())
    assert f"check_{name}" in [n.name for n in tree.body if isinstance(n, ast.FunctionDef)]
    assert inspect.getdoc(fn).startswith(f"Check your ``{name}``")
    assert f"check_{name}" in ex.__all__ and f"check_{name}" in chapter.__all__


def test_all_lists_the_checkers_and_nothing_unknown():
    checkers = {n for n in ex.__all__ if n.startswith("check_")}
    assert checkers == {f"check_{n}" for n in NAMES}
    assert all(hasattr(ex, n) for n in ex.__all__)
    assert len(ex.__all__) == len(set(ex.__all__))


def test_two_exercises_per_chapter_02_to_06_and_the_metric_in_07():
    for stem in ("02_breakpoint_geometry", "03_confidence_maps", "04_temporal_matching",
                 "05_hausdorff_calibration", "06_training_a_4_channel_segmenter"):
        assert len(ex.exercise_names(stem)) >= 2, stem
        assert (REPO_ROOT / "notebooks" / f"{stem}.ipynb").is_file()
    # IDR is defined in chapter 07: its exercise sits there, not before it
    assert ex.exercise_names("07_evaluation_and_ablations") == ["instance_detection_rate"]


@pytest.mark.parametrize("name", NAMES)
def test_every_case_is_named_once(name):
    """"wrong on <case>" must point at one input: descriptions are set and distinct."""
    descs = [d for d, _ in ex.EXERCISES[name].cases]
    assert all(d.strip() for d in descs) and len(set(descs)) == len(descs)


# -------------------------------------------- answers a student may write


def test_textbook_projection_passes():
    """Divide by z everywhere and flag z > 0: behind the camera uv are not compared."""
    def project_pinhole(xyz, K, T_cam_lidar):
        cam = xyz @ T_cam_lidar[:3, :3].T + T_cam_lidar[:3, 3]
        uvw = cam @ K.T
        return uvw[:, :2] / uvw[:, 2:3], cam[:, 2] > 0

    assert ex.check_project_pinhole(project_pinhole).status == "correct"

    def nan_behind(xyz, K, T_cam_lidar):
        uv, ok = project_pinhole(xyz, K, T_cam_lidar)
        return np.where(ok[:, None], uv, np.nan), ok

    assert ex.check_project_pinhole(nan_behind).status == "correct"

    def all_valid(xyz, K, T_cam_lidar):
        uv, ok = project_pinhole(xyz, K, T_cam_lidar)
        return uv, np.ones_like(ok)

    r = ex.check_project_pinhole(all_valid)
    assert r.status == "wrong"
    assert r.message == "points behind the camera (z <= 0) must be flagged invalid"

    def bad_uv_ahead(xyz, K, T_cam_lidar):
        uv, ok = project_pinhole(xyz, K, T_cam_lidar)
        return uv + 1.0, ok

    r = ex.check_project_pinhole(bad_uv_ahead)
    assert r.status == "wrong" and r.message.startswith("wrong on points ahead of the car")


STRICT = "uses > where the rule is >= (the boundary case counts)"


def test_boundary_of_gradient_signs():
    """A deviation of exactly d_th is a breakpoint; > is named, >= in another form passes."""
    G = ex.gradient_signs(ex._STEPS, 0.0, 0.5)
    assert G.tolist() == [0, 0, 0, 1, -1, 0, 0, -1, 1, -1, 0]

    def signs(d, theta, d_th=0.4, strict=False):
        d = np.asarray(d, dtype=float)
        G = np.zeros(len(d), dtype=int)
        for i in range(len(d) - 2):
            d_p = 1.0 / (2.0 * np.cos(theta) / d[i + 1] - 1.0 / d[i])  # the 1/d form
            if not d_p > 0:
                d_p = np.inf
            dev = d[i + 2] - d_p
            if (abs(dev) > d_th) if strict else (abs(dev) >= d_th):
                G[i + 2] = np.sign(dev)
        return G

    assert ex.check_gradient_signs(signs).status == "correct"
    r = ex.check_gradient_signs(lambda d, theta, d_th=0.4: signs(d, theta, d_th, True))
    assert r.status == "wrong" and r.message == STRICT


def test_boundary_of_instance_detection_rate():
    """An instance with exactly 20 % of its pixels predicted counts."""
    from scipy.ndimage import label as components

    from smallobs_lite.evaluation.segmentation import frame_counts

    assert ex.instance_detection_rate(ex._PRED_EDGE, ex._LABEL_EDGE) == 2 / 3
    c = frame_counts(ex._PRED_EDGE, ex._LABEL_EDGE)
    assert c["detected_flags"] == [True, True, False]

    def rate(pred, label, min_overlap=0.2, strict=False):
        ids, n = components(label == 2)  # 4-connected by default
        if n == 0:
            return float("nan")
        found = 0
        for i in range(1, n + 1):
            hits, size = np.sum((pred == 2) & (ids == i)), np.sum(ids == i)
            found += bool(hits > min_overlap * size if strict else hits >= min_overlap * size)
        return found / n

    assert ex.check_instance_detection_rate(rate).status == "correct"
    r = ex.check_instance_detection_rate(lambda p, lab, m=0.2: rate(p, lab, m, True))
    assert r.status == "wrong" and r.message == STRICT


def test_copying_the_papers_rodrigues_is_named():
    """The paper prints the coefficient of W² as (1 − cos ‖ω‖²)/‖ω‖² (paper §IV-C)."""
    typo = "the paper's typo: (1 − cos ‖ω‖²)/‖ω‖² for (1 − cos ‖ω‖)/‖ω‖²"

    def K(w):
        return np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])

    def as_printed(omega):
        t = np.linalg.norm(omega)
        return np.eye(3) + np.sin(t) / t * K(omega) + (1 - np.cos(t**2)) / t**2 * K(omega) \
            @ K(omega)

    def as_printed_with_limit(omega):
        if np.linalg.norm(omega) < 1e-8:
            return np.eye(3) + K(omega) + 0.5 * K(omega) @ K(omega)
        return as_printed(omega)

    for fn in (as_printed, as_printed_with_limit):
        r = ex.check_rodrigues(fn)
        assert r.status == "wrong" and r.message == typo, (fn.__name__, r)

    def over_t(omega):
        t = np.linalg.norm(omega)
        if t < 1e-8:
            return np.eye(3) + K(omega)
        return np.eye(3) + np.sin(t) / t * K(omega) + (1 - np.cos(t)) / t * K(omega) @ K(omega)

    r = ex.check_rodrigues(over_t)
    assert r.status == "wrong" and "(1 − cos ‖ω‖)/‖ω‖ W²" in r.message

    def no_one_minus(omega):
        t = np.linalg.norm(omega)
        if t < 1e-8:
            return np.eye(3) + K(omega) + 0.5 * K(omega) @ K(omega)
        return np.eye(3) + np.sin(t) / t * K(omega) + np.cos(t**2) / t**2 * K(omega) @ K(omega)

    r = ex.check_rodrigues(no_one_minus)
    assert r.status == "wrong" and r.message.startswith("cos(‖ω‖²)/‖ω‖²"), r


def test_references_agree_with_the_package():
    import cv2
    from scipy.spatial.distance import directed_hausdorff

    from smallobs_lite.data import Calibration
    from smallobs_lite.evaluation.segmentation import frame_counts
    from smallobs_lite.geometry import project, so3_exp
    from smallobs_lite.lidar.breakpoints import predict_range
    from smallobs_lite.maps.confidence import splat_gaussians
    from smallobs_lite.segmenter.model import class_weights

    rng = np.random.default_rng(3)
    d1, d2 = rng.uniform(3, 30, 50), rng.uniform(3, 30, 50)
    np.testing.assert_allclose(ex.predict_range(d1, d2, 0.01), predict_range(d1, d2, 0.01))
    for w in (np.zeros(3), rng.normal(size=3), 1e-9 * rng.normal(size=3)):
        np.testing.assert_allclose(ex.rodrigues(w), so3_exp(w), atol=1e-12)
    counts = np.array([5e6, 2e6, 3e3])
    np.testing.assert_allclose(ex.class_weights(counts), class_weights(counts).numpy(),
                               rtol=1e-6)
    u, v = rng.integers(0, 60, 5), rng.integers(0, 40, 5)
    np.testing.assert_allclose(ex.gaussian_splat(u, v, 60, 40, 4.0),
                               splat_gaussians(u, v, 60, 40, sigma=4.0, radius=80), atol=1e-6)
    mask = np.zeros((40, 60), bool)
    mask[5:9, 30:40] = True
    pts = rng.uniform(0, 40, (7, 2))
    ref = directed_hausdorff(pts, np.argwhere(mask)[:, ::-1].astype(float))[0]
    assert ex.directed_hausdorff_px(pts, mask) == pytest.approx(ref)
    c = frame_counts(ex._PRED, ex._LABEL)
    assert ex.instance_detection_rate(ex._PRED, ex._LABEL) == c["detected"] / c["instances"]
    cal = Calibration(K=ex._K, T_cam_lidar=ex._T, width=640, height=360, source="test")
    uv, ok = ex.project_pinhole(ex._PTS, ex._K, ex._T)
    pr = project(ex._PTS, cal)
    np.testing.assert_allclose(uv[ok & pr.valid], pr.uv[ok & pr.valid], atol=1e-9)
    assert not ok[3] and not pr.valid[3]
    a = ex._PATCH.astype(np.float32)
    b = (a * 0.5 + rng.normal(0, 20, a.shape)).astype(np.float32)
    cv = cv2.matchTemplate(a, b, cv2.TM_CCOEFF_NORMED)[0, 0]
    assert ex.ncc(a, b) == pytest.approx(float(cv), abs=1e-4)
    # colour patches: OpenCV takes one mean per channel, and so does the reference
    from smallobs_lite.course.exercises import ch04_temporal as ch04

    a3 = ch04._COLOUR.astype(np.float32)
    b3 = (a3 * np.array([1.0, 0.6, 1.4]) + np.array([10, 60, -5]) +
          rng.normal(0, 20, a3.shape)).astype(np.float32)
    cv3 = cv2.matchTemplate(a3, b3, cv2.TM_CCOEFF_NORMED)[0, 0]
    assert ex.ncc(a3, b3) == pytest.approx(float(cv3), abs=1e-4)
    assert abs(ch04._one_mean(a3, b3) - float(cv3)) > 0.01


def test_the_ncc_checker_on_colour_patches():
    """The textbook answer (one mean per channel) passes; one mean over all channels, the
    mistake the chapter's text warns of, gets the message that names it."""
    from smallobs_lite.course.exercises import ch04_temporal as ch04

    def textbook(patch, template):
        a = np.asarray(patch, float)
        b = np.asarray(template, float)
        a = a - a.mean(axis=(0, 1))
        b = b - b.mean(axis=(0, 1))
        den = np.sqrt((a ** 2).sum() * (b ** 2).sum())
        return float((a * b).sum() / den) if den > 0 else float("nan")

    assert ex.check_ncc(textbook).status == "correct"
    r = ex.check_ncc(ch04._one_mean)
    assert r.status == "wrong" and "one mean per channel" in r.message
    assert "colour cast" in r.message


# ------------------------------------------------------------------ student copy


def test_student_copy_replaces_solution_cells(tmp_path, capsys):
    from smallobs_lite.cli import main

    out = tmp_path / "student"
    assert main(["student-copy", str(out)]) == 0
    assert "exercise(s) stubbed" in capsys.readouterr().out
    teacher = sorted((REPO_ROOT / "notebooks").glob("*.ipynb"))
    assert sorted(p.name for p in out.glob("*.ipynb")) == [p.name for p in teacher]
    assert (out / "README.md").is_file()
    stubbed = 0
    for p in teacher:
        t = nbformat.read(p, as_version=4)
        s = nbformat.read(out / p.name, as_version=4)
        assert len(t.cells) == len(s.cells)
        for tc, sc in zip(t.cells, s.cells, strict=True):
            name = tc.metadata.get("exercise")
            if name and "solution" in tc.metadata.get("tags", []):
                assert sc.source == ex.stub(name) and "raise NotImplementedError" in sc.source
                assert "solution" not in sc.metadata["tags"]
                stubbed += 1
            else:
                assert sc.source == tc.source
    assert stubbed == len(ex.EXERCISES)
    # refused when it exists, replaced with --overwrite
    assert main(["student-copy", str(out)]) == 2
    assert "--overwrite" in capsys.readouterr().err
    assert main(["student-copy", str(out), "--overwrite"]) == 0


def test_student_copy_bad_inputs_leave_nothing(tmp_path):
    src = tmp_path / "nbs"
    src.mkdir()
    with pytest.raises(FileNotFoundError, match="no notebooks"):
        ex.student_copy(tmp_path / "out", src)
    (src / "a.ipynb").write_text(json.dumps({"cells": "not a notebook"}))
    with pytest.raises(ValueError, match="a.ipynb"):
        ex.student_copy(tmp_path / "out", src)
    assert not (tmp_path / "out").exists()
    assert [p.name for p in tmp_path.iterdir()] == ["nbs"]  # no temporary folder left
    with pytest.raises(ValueError, match="must not be the notebooks folder"):
        ex.student_copy(src / "inner", src)


def test_hint_and_solution_show_once_as_a_cells_last_value(capsys):
    """``hint(NAME)`` as the last line of a cell prints the text once: the returned string
    gives the notebook nothing more to show (no second, escaped Out[] repr)."""
    from IPython.core.interactiveshell import InteractiveShell

    fmt = InteractiveShell.instance().display_formatter
    for value in (ex.hint("predict_range"), ex.solution("rodrigues")):
        assert isinstance(value, str)
        data, _ = fmt.format(value)
        assert not data, data
    out = capsys.readouterr().out
    assert out.count("sinusoid") == 1 and out.count("def rodrigues") == 1
    assert fmt.format("a plain string")[0]  # what the notebook would have shown again


def test_widen_weight_textbook_answers_pass_and_mistakes_are_named():
    """Zeros for the new fourth input channel, appended after R, G, B: numpy or torch."""
    import torch

    def with_numpy(w_rgb):
        w = np.asarray(w_rgb)
        out = np.zeros((w.shape[0], 4) + w.shape[2:], w.dtype)
        out[:, :3] = w
        return out

    def with_torch(w_rgb):
        w = torch.as_tensor(w_rgb)
        return torch.cat([w, torch.zeros_like(w[:, :1])], dim=1)

    assert ex.check_widen_weight(with_numpy).status == "correct"
    assert ex.check_widen_weight(with_torch).status == "correct"

    def mean_init(w_rgb):
        w = np.asarray(w_rgb)
        return np.concatenate([w, w.mean(axis=1, keepdims=True)], axis=1)

    def zeros_first(w_rgb):
        w = np.asarray(w_rgb)
        return np.concatenate([np.zeros_like(w[:, :1]), w], axis=1)

    def random_init(w_rgb):
        w = np.asarray(w_rgb)
        return np.concatenate([w, np.random.default_rng(0).normal(size=w[:, :1].shape)], 1)

    r = ex.check_widen_weight(mean_init)
    assert r.status == "wrong" and "start it at zero" in r.message
    r = ex.check_widen_weight(zeros_first)
    assert r.status == "wrong" and "channels 0-2" in r.message
    assert ex.check_widen_weight(random_init).status == "wrong"
    # the package's own widen_first_conv does the same on a network
    from smallobs_lite.segmenter.model import CompactSegmenter, widen_first_conv

    net3 = CompactSegmenter(3)
    w3 = net3.first_conv.weight.detach().numpy()
    w4 = widen_first_conv(net3).first_conv.weight.detach().numpy()
    np.testing.assert_array_equal(ex.widen_weight(w3), w4)


def test_a_splat_cut_at_three_sigma_as_the_chapter_writes_it_passes():
    """Chapter 03's C(q) is evaluated in the +-3 sigma patch of each anchor and 0 beyond."""
    def cut(u, v, width, height, sigma=5.0):
        out = np.zeros((height, width), np.float32)
        h = int(np.ceil(3 * sigma))
        for uu, vv in zip(u, v, strict=True):
            r0, r1 = max(vv - h, 0), min(vv + h + 1, height)
            c0, c1 = max(uu - h, 0), min(uu + h + 1, width)
            rr, cc = np.mgrid[r0:r1, c0:c1]
            g = np.exp(-((rr - vv) ** 2 + (cc - uu) ** 2) / (2 * sigma**2))
            out[r0:r1, c0:c1] = np.maximum(out[r0:r1, c0:c1], g)
        return out

    assert ex.check_gaussian_splat(cut).status == "correct"

    def too_narrow(u, v, width, height, sigma=5.0):  # cut at 1 sigma: wrong
        m = cut(u, v, width, height, sigma)
        return np.where(m < np.exp(-0.5), 0, m).astype(np.float32)

    assert ex.check_gaussian_splat(too_narrow).status == "wrong"


def test_the_idr_checker_names_the_papers_reading():
    """An answer that implements the paper's sentence (the share of a predicted
    component) is told that it is the paper's reading and which one the course asks for,
    not that it counts one pixel."""
    from scipy.ndimage import label as components

    from smallobs_lite.course.exercises import ch07_metrics as ch07

    def papers(pred, label, min_overlap=0.2):
        four = [[0, 1, 0], [1, 1, 1], [0, 1, 0]]
        inst, n = components(label == 2, structure=four)
        if n == 0:
            return float("nan")
        comp, _ = components(pred == 2, structure=four)
        hits = 0
        for i in range(1, n + 1):
            for c in set(comp[(inst == i) & (comp > 0)].tolist()):
                if ((comp == c) & (inst == i)).sum() / (comp == c).sum() > min_overlap:
                    hits += 1
                    break
        return hits / n

    r = ex.check_instance_detection_rate(papers)
    assert r.status == "wrong" and "paper's own wording" in r.message
    assert "course's reading" in r.message and "one pixel" not in r.message.split(";")[0]
    assert ch07._paper_reading(ch07._PRED_BLOB, ch07._LABEL_BLOB) == 0.0
    assert ch07.instance_detection_rate(ch07._PRED_BLOB, ch07._LABEL_BLOB) == 1.0
    # the one-pixel mistake still gets its own message
    r = ex.check_instance_detection_rate(ch07._any_overlap)
    assert r.status == "wrong" and "not one pixel" in r.message


def test_farthest_hit_accepts_the_rings_as_the_hint_builds_them():
    """The hint says np.unique of the ring column: an answer that returns that array (or a
    list) is as right as one that returns a tuple."""
    def with_array(points, lidar_labels, distances):
        inst = np.asarray(lidar_labels)[:, 1].astype(int)
        hit = [i for i in np.unique(inst[inst > 0]) if i in distances]
        if not hit:
            return None
        far = max(hit, key=lambda i: distances[i])
        return far, distances[far], np.unique(np.asarray(points)[inst == far, 4])

    assert ex.check_farthest_hit(with_array).status == "correct"
    r = ex.check_farthest_hit(lambda p, lab, d: None)
    assert r.status == "wrong"


def test_wrong_axis_and_missing_translation_are_named_as_students_write_them():
    """A student's torch.cat on dim 0 (a new output filter) and a projection with the
    rotation only each get the message naming that mistake, not a generic one."""
    import torch

    def cat_dim0(w_rgb):
        w = torch.as_tensor(w_rgb)
        return torch.cat([w, torch.zeros_like(w[:1])], dim=0)

    r = ex.check_widen_weight(cat_dim0)
    assert r.status == "wrong" and "axis 0" in r.message

    def rotation_only(xyz, K, T_cam_lidar):
        R = np.asarray(T_cam_lidar)[:3, :3]
        cam = np.asarray(xyz) @ R.T
        with np.errstate(divide="ignore", invalid="ignore"):
            uv = (cam @ np.asarray(K).T)[:, :2] / cam[:, 2:3]
        return uv, cam[:, 2] > 0

    r = ex.check_project_pinhole(rotation_only)
    assert r.status == "wrong" and "translation" in r.message
