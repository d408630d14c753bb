"""The machinery of the exercises: the :class:`Exercise` record, the registry ``EXERCISES``
that the chapter modules fill through :func:`register`, and the functions a notebook calls
(:func:`check`, :func:`hint`, :func:`solution`, :func:`stub`, :func:`exercise_names`).

The exercises themselves (reference solutions, typical mistakes, test cases and the explicit
``check_<name>`` functions) live in the chapter modules ``ch02_breakpoints`` ...
``ch06_segmenter`` of this package.
"""

from __future__ import annotations

import functools
import inspect
import textwrap
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

__all__ = ["NOT_ATTEMPTED", "WRONG", "CORRECT", "Exercise", "CheckResult", "EXERCISES",
           "register", "check", "hint", "solution", "stub", "exercise_names"]

NOT_ATTEMPTED, WRONG, CORRECT = "not attempted", "wrong", "correct"


# ----------------------------------------------------------------- the exercises


@dataclass
class Exercise:
    """One exercise: its reference, the inputs a checker tries and known mistakes."""

    name: str
    notebook: str
    signature: str
    task: str
    hint: str
    reference: Callable
    cases: list  # [(description, args tuple)]
    mistakes: list = field(default_factory=list)  # [(function, message)]
    rtol: float = 1e-6
    atol: float = 1e-6
    #: ``compare(got, expected, rtol, atol) -> bool`` when plain closeness of every output
    #: is not the rule (e.g. values that are undefined where the reference flags them).
    compare: Callable | None = None

    def same(self, got, expected) -> bool:
        """Whether output ``got`` agrees with ``expected`` (the reference's or a mistake's)."""
        return (self.compare or _same)(got, expected, self.rtol, self.atol)

    @property
    def stub(self) -> str:
        """The student's starting cell."""
        doc = textwrap.indent(textwrap.fill(self.task, 84), "    ")
        return (f"def {self.name}{self.signature}:\n    \"\"\"\n{doc}\n    \"\"\"\n"
                f"    raise NotImplementedError(\"exercise {self.name}: write me\")\n")


EXERCISES: dict[str, Exercise] = {}


def register(ex: Exercise) -> None:
    """Add ``ex`` to ``EXERCISES`` (the chapter modules call it as they are imported)."""
    EXERCISES[ex.name] = ex


# ----------------------------------------------------------------- checking


@dataclass
class CheckResult:
    """What a checker found; shown as one line in a notebook."""

    exercise: str
    status: str
    message: str

    @property
    def passed(self) -> bool:
        return self.status == CORRECT

    def __repr__(self) -> str:
        mark = {CORRECT: "✔", WRONG: "✘", NOT_ATTEMPTED: "…"}[self.status]
        return f"{mark} {self.exercise}: {self.status} — {self.message}"

    def _repr_html_(self) -> str:
        import html

        colour = {CORRECT: "#1a7f37", WRONG: "#cf222e", NOT_ATTEMPTED: "#9a6700"}[self.status]
        return (f"<span style='color:{colour}'><b>{html.escape(self.status)}</b></span> "
                f"<code>{html.escape(self.exercise)}</code>: {html.escape(self.message)}")


def _same(a, b, rtol: float, atol: float) -> bool:
    if a is None or b is None:
        return a is None and b is None
    if isinstance(a, tuple) and isinstance(b, tuple):
        return len(a) == len(b) and all(_same(x, y, rtol, atol) for x, y in zip(a, b,
                                                                                strict=True))
    if isinstance(b, tuple) or isinstance(a, tuple):
        return False
    try:
        x = np.asarray(a, dtype=np.float64)
        y = np.asarray(b, dtype=np.float64)
    except (TypeError, ValueError):
        return False
    if x.shape != y.shape:
        return False
    return bool(np.allclose(x, y, rtol=rtol, atol=atol, equal_nan=True))


#: The package whose own functions are no answer (the notebooks import some of them under
#: the exercises' names, and the reference solutions live in it too).
_PACKAGE = __name__.split(".")[0]


def _package_origin(fn, ex: Exercise) -> str | None:
    """``module.qualname`` when ``fn`` is the package's own code (an implementation such as
    ``smallobs_lite.lidar.breakpoints.predict_range`` or a reference solution of this
    package), else None. The exercise's registered typical mistakes are the checker's own
    fixtures and are judged as usual."""
    f = fn
    while isinstance(f, functools.partial):
        f = f.func
    f = getattr(f, "__func__", f)  # a bound method: its function
    if any(f is wrong for wrong, _ in ex.mistakes):
        return None
    module = getattr(f, "__module__", None)
    if not isinstance(module, str):
        module = type(f).__module__
    if module != _PACKAGE and not module.startswith(_PACKAGE + "."):
        return None
    name = getattr(f, "__qualname__", None) or type(f).__qualname__
    return f"{module}.{name}"


def _outputs(fn, ex: Exercise):
    out = []
    for _, args in ex.cases:
        with np.errstate(all="ignore"):
            out.append(fn(*[a.copy() if isinstance(a, np.ndarray) else a for a in args]))
    return out


def _get(name: str) -> Exercise:
    if name not in EXERCISES:
        raise KeyError(f"exercise: unknown {name!r} (choose from {', '.join(EXERCISES)})")
    return EXERCISES[name]


def check(name: str, fn: Callable) -> CheckResult:
    """Check ``fn`` against exercise ``name``: "correct", "wrong" (with the kind of input
    that fails or the typical mistake recognised) or "not attempted" (it raised
    ``NotImplementedError``, or it is the package's own function, e.g. one a notebook
    imported under the exercise's name, or a reference solution)."""
    ex = _get(name)
    if not callable(fn):
        return CheckResult(name, WRONG, f"expected a function, got {type(fn).__name__}")
    origin = _package_origin(fn, ex)
    if origin is not None:
        return CheckResult(name, NOT_ATTEMPTED, f"that is the package's own {origin}, not "
                           "your answer: write your own function in the exercise cell, run "
                           "that cell, then this one again")
    expected = _outputs(ex.reference, ex)
    got = []
    for desc, args in ex.cases:
        try:
            with np.errstate(all="ignore"):
                g = fn(*[a.copy() if isinstance(a, np.ndarray) else a for a in args])
        except NotImplementedError:
            return CheckResult(name, NOT_ATTEMPTED, "the function still raises "
                               "NotImplementedError: write it, then run this cell again")
        except Exception as e:  # noqa: BLE001 - the learner's code may raise anything
            return CheckResult(name, WRONG, f"raised {type(e).__name__} on {desc}: {e}")
        got.append(g)
    failing = [desc for (desc, _), g, e in zip(ex.cases, got, expected, strict=True)
               if not ex.same(g, e)]
    if not failing:
        return CheckResult(name, CORRECT, f"all {len(ex.cases)} cases agree")
    for wrong, message in ex.mistakes:
        if all(ex.same(g, w) for g, w in zip(got, _outputs(wrong, ex), strict=True)):
            return CheckResult(name, WRONG, message)
    return CheckResult(name, WRONG, f"wrong on {failing[0]}" +
                       (f" (and {len(failing) - 1} more case(s))" if len(failing) > 1 else ""))


class Printed(str):
    """A string that has been printed already: as a cell's last value IPython shows it
    once (the print), not a second time as an escaped ``Out[]`` repr."""

    def _ipython_display_(self) -> None:
        pass


def hint(name: str) -> str:
    """A nudge for exercise ``name`` (printed, and returned)."""
    text = _get(name).hint
    print(text)
    return Printed(text)


def solution(name: str) -> str:
    """The reference solution's source (printed, and returned)."""
    src = inspect.getsource(_get(name).reference)
    print(src)
    return Printed(src)


def stub(name: str) -> str:
    """The stub cell that the student copy holds for exercise ``name``."""
    return _get(name).stub


def exercise_names(notebook: str | None = None) -> list[str]:
    """Exercise names, optionally those of one notebook (e.g. "02_breakpoint_geometry")."""
    return [n for n, e in EXERCISES.items() if notebook is None or e.notebook == notebook]
