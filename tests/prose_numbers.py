"""The rule for numbers in a chapter's prose: each comes from the chapter's own run, or
its sentence says where it comes from.

The rule (stated for authors in ``notebooks/README.md``, "Numbers in the prose"):

* **Which numbers.** Every number in a markdown cell, outside code spans, code blocks,
  LaTeX, links and HTML tags: decimals (``0.26``), numbers with thousands separators
  (``1,746``) and integers of 10 or more. Integers below 10 are counting words ("two
  rows", "chapter 5") and are not checked; nor are a heading's section numbers or the
  reading-time line (``*Time: …*``), nor a citation's year ("Paszke et al. 2016").
* **Matched against** every number in the chapter's outputs (printed text, displayed
  markdown or HTML), every number in its code cells (a parameter the chapter sets) and
  the package's parameter defaults (``python -m smallobs_lite params --json``).
* **Tolerance**: the prose's own precision. ``0.26`` matches an output ``0.2613`` (it
  rounds to it: within half a unit of its last digit), not ``0.2649``; a percentage
  ``64`` also matches a share ``0.64``. ``1,745`` does not match ``1746``. A number the
  prose marks as approximate ("about", "around", "nearly", "roughly", "~", "≈") matches
  within 15 % of itself.
* **A number from elsewhere names its source in its sentence**: the paper (or one of its
  tables and figures), the authors' code, the dataset, a datasheet, a committed record
  (``results/…``), another chapter (``chapter 03``), or, in a code span, a command
  (```python -m …```) or a file of the repository (```tests/bench/….py```,
  ```results/ablation.md```).
  Such numbers are not checked here: the command or the record is where to check them.
"""

from __future__ import annotations

import re

#: Words that mark the number after them as approximate.
_APPROX = re.compile(r"(?:\babout|\baround|\bnearly|\broughly|~|≈)\s*$", re.I)
#: A number in prose: not part of a word, a path, a version (1.2.3) or a range's sign.
_NUMBER = re.compile(r"(?<![\w.\-/#§^])(\d{1,3}(?:,\d{3})+|\d+(?:\.\d+)?)(?![\w]|\.\d)")
#: A number in an output or a code cell.
_ANY_NUMBER = re.compile(r"\d[\d,]*(?:\.\d+)?(?:[eE]-?\d+)?")
#: Words that name where a number comes from, when it is not the chapter's run.
_SOURCE = re.compile(r"\bpaper\b|\bpaper's\b|\bauthors'|\bTables? \d|\bFig(?:ure|\.)? ?\d|"
                     r"\bdataset\b|\bdatasheet\b|results/|\bchapters? \d\d|\u27e8cmd\u27e9", re.I)
_SENTENCE = re.compile(r"(?<=[.!?])\s+(?=[A-Z*(\u27e8])|\n\s*\n|\n\s*[-*] |\n\s*\d+\. ")


def _strip(markdown: str) -> str:
    """Markdown without the parts whose numbers are not prose: a code span holding a
    command becomes a source marker."""
    s = re.sub(r"```.*?```", " ", markdown, flags=re.S)
    s = re.sub(r"`(?:python |bash )[^`]*`|`[\w./-]+\.(?:py|md|json)`|`results/[^`]*`",
               "\u27e8cmd\u27e9", s)
    s = re.sub(r"`[^`]*`", " ", s)
    s = re.sub(r"\$\$.*?\$\$", " ", s, flags=re.S)
    s = re.sub(r"\$[^$\n]*\$", " ", s)
    s = re.sub(r"\]\([^)]*\)", "]", s)
    s = re.sub(r"<[^>]+>", " ", s)
    s = re.sub(r"^\s*#+\s*[\d.]*", "", s, flags=re.M)        # heading numbers
    s = re.sub(r"^\s*\*Time:.*$", "", s, flags=re.M)        # reading-time estimate
    s = re.sub(r"\bet al\.,? \(?\d{4}\)?", "et al.", s)       # a citation's year
    return s


def prose_numbers(markdown: str) -> list[tuple[str, str, bool, bool]]:
    """(number as written, its sentence, whether the sentence names a source, whether the
    number is marked approximate) for every checked number of a markdown cell."""
    out = []
    for sentence in _SENTENCE.split(_strip(markdown)):
        if not sentence:
            continue
        sourced = bool(_SOURCE.search(sentence))
        for m in _NUMBER.finditer(sentence):
            q = m.group(1)
            if "." not in q and "," not in q and int(q) < 10:
                continue
            approx = bool(_APPROX.search(sentence[:m.start()]))
            out.append((q, " ".join(sentence.split()), sourced, approx))
    return out


def numbers_in(text: str) -> list[float]:
    vals = []
    for m in _ANY_NUMBER.finditer(text):
        try:
            vals.append(float(m.group(0).replace(",", "")))
        except ValueError:
            continue
    return vals


def matches(quoted: str, values, approx: bool = False) -> bool:
    """Whether ``quoted`` (as written in prose) is one of ``values`` at its precision
    (``approx``: within 15 % of it)."""
    digits = len(quoted.split(".")[1]) if "." in quoted else 0
    x = float(quoted.replace(",", ""))
    tol = 0.5 * 10.0 ** -digits + 1e-9
    if approx:
        tol = max(tol, 0.15 * abs(x))
    return any(abs(v - x) <= tol or abs(100.0 * v - x) <= tol for v in values)


def output_text(nb) -> str:
    parts = []
    for c in nb.cells:
        if c.cell_type != "code":
            continue
        for o in c.get("outputs", []):
            t = o.get("text", "")
            parts.append(t if isinstance(t, str) else "".join(t))
            data = o.get("data", {})
            for k in ("text/plain", "text/markdown", "text/html"):
                v = data.get(k, "")
                parts.append(v if isinstance(v, str) else "".join(v))
    return "\n".join(parts)


def parameter_text() -> str:
    """Every default of the package's parameters, as ``params --json`` prints them."""
    import json

    from smallobs_lite.params import MethodParams, RefineParams, TrainParams

    return json.dumps([MethodParams().to_dict(), TrainParams().to_dict(),
                       RefineParams().to_dict()])


def unsourced_numbers(nb) -> list[tuple[int, str, str]]:
    """(cell index, number, sentence) of every prose number of an executed notebook that
    neither matches its run (outputs, code, parameter defaults) nor names a source."""
    values = numbers_in(output_text(nb))
    values += numbers_in("\n".join(c.source for c in nb.cells if c.cell_type == "code"))
    values += numbers_in(parameter_text())
    values = sorted(set(values))
    bad = []
    for i, c in enumerate(nb.cells):
        if c.cell_type != "markdown":
            continue
        for q, sentence, sourced, approx in prose_numbers(c.source):
            if not sourced and not matches(q, values, approx):
                bad.append((i, q, sentence))
    return bad
