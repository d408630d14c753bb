"""Exercises with checkers for notebooks 01–07.

Each exercise asks for one small function of the method. A notebook cell holds the
learner's function (a stub raising ``NotImplementedError`` in the student copy), the next
cell calls the checker::

    from smallobs_lite.course.exercises import check_predict_range, hint, solution
    check_predict_range(predict_range)      # correct / wrong (on what input) / not attempted
    hint("predict_range")                   # a nudge
    solution("predict_range")               # the reference solution's source

A checker runs the function on hand-picked inputs, each with a description ("a straight
wall at 40°", "the point behind the camera"). When an answer is wrong it names the kind
of input that fails — or, when the answer behaves exactly like a known typical mistake,
that mistake ("sign of G reversed") — and never prints the expected value.

``python -m smallobs_lite student-copy OUT_DIR`` writes the notebooks with every solution
cell (metadata ``"exercise": NAME`` and tag ``solution``) replaced by the stub.

The package, one module per job:

``core``               the ``Exercise`` record, the registry ``EXERCISES`` and its
                       ``register``; ``check``, ``hint``, ``solution``, ``stub``,
                       ``exercise_names``
``ch01_data``          ``farthest_hit``
``ch02_breakpoints``   ``predict_range``, ``gradient_signs``
``ch03_maps``          ``gaussian_splat``, ``project_pinhole``
``ch04_temporal``      ``ncc``, ``accept_match``
``ch05_extrinsics``    ``rodrigues``, ``directed_hausdorff_px``
``ch06_segmenter``     ``widen_weight``, ``class_weights``
``ch07_metrics``       ``instance_detection_rate``
``student``            ``student_notebook``, ``student_copy``

A chapter module holds its exercises' reference solutions, typical mistakes and test
cases, registers them (importing this package imports the chapters in order, 01 to 07)
and defines one explicit ``check_<name>`` function per exercise. A new exercise needs
its ``register(Exercise(...))`` call and its ``check_<name>`` in the chapter module, and
the checker listed below and in ``__all__``.

Explained in the exercise sections of notebooks 01–07 (see ``notebooks/README.md``).
"""

from __future__ import annotations

# The chapters register their exercises on import: keep them in the notebooks' order.
from .ch01_data import check_farthest_hit
from .ch01_data import farthest_hit as farthest_hit
from .ch02_breakpoints import _STEPS as _STEPS
from .ch02_breakpoints import _box_profile as _box_profile
from .ch02_breakpoints import _wall as _wall
from .ch02_breakpoints import check_gradient_signs, check_predict_range
from .ch02_breakpoints import gradient_signs as gradient_signs
from .ch02_breakpoints import predict_range as predict_range
from .ch03_maps import _K as _K
from .ch03_maps import _PTS as _PTS
from .ch03_maps import _T as _T
from .ch03_maps import check_gaussian_splat, check_project_pinhole
from .ch03_maps import gaussian_splat as gaussian_splat
from .ch03_maps import project_pinhole as project_pinhole
from .ch04_temporal import _PATCH as _PATCH
from .ch04_temporal import _SCORES as _SCORES
from .ch04_temporal import accept_match as accept_match
from .ch04_temporal import check_accept_match, check_ncc
from .ch04_temporal import ncc as ncc
from .ch05_extrinsics import _MASK as _MASK
from .ch05_extrinsics import check_directed_hausdorff_px, check_rodrigues
from .ch05_extrinsics import directed_hausdorff_px as directed_hausdorff_px
from .ch05_extrinsics import rodrigues as rodrigues
from .ch06_segmenter import check_class_weights, check_widen_weight
from .ch06_segmenter import class_weights as class_weights
from .ch06_segmenter import widen_weight as widen_weight
from .ch07_metrics import _LABEL as _LABEL
from .ch07_metrics import _LABEL_EDGE as _LABEL_EDGE
from .ch07_metrics import _PRED as _PRED
from .ch07_metrics import _PRED_EDGE as _PRED_EDGE
from .ch07_metrics import check_instance_detection_rate
from .ch07_metrics import instance_detection_rate as instance_detection_rate
from .core import CORRECT as CORRECT
from .core import EXERCISES, CheckResult, check, exercise_names, hint, solution, stub
from .core import NOT_ATTEMPTED as NOT_ATTEMPTED
from .core import WRONG as WRONG
from .core import Exercise as Exercise
from .student import student_copy, student_notebook

# What ``from smallobs_lite.course.exercises import *`` gives a notebook: the checkers and
# helpers, not the reference solutions (those stay reachable as attributes, e.g. for the
# tests, and through ``solution(name)``).
__all__ = [
    "EXERCISES", "CheckResult", "check", "hint", "solution", "stub", "exercise_names",
    "student_notebook", "student_copy",
    "check_farthest_hit",
    "check_predict_range", "check_gradient_signs",
    "check_gaussian_splat", "check_project_pinhole",
    "check_ncc", "check_accept_match",
    "check_rodrigues", "check_directed_hausdorff_px",
    "check_widen_weight", "check_class_weights", "check_instance_detection_rate",
]
