"""The rule for numbers in a chapter's prose (tests/prose_numbers.py), on hand-made cells."""

from __future__ import annotations

import nbformat

from .prose_numbers import matches, prose_numbers, unsourced_numbers


def _nb(markdown: str, output: str, code: str = "x = 1"):
    nb = nbformat.v4.new_notebook()
    cell = nbformat.v4.new_code_cell(code)
    cell.outputs = [nbformat.v4.new_output("stream", name="stdout", text=output)]
    nb.cells = [nbformat.v4.new_markdown_cell(markdown), cell]
    return nb


def test_a_number_matches_at_the_precision_the_prose_writes():
    assert matches("0.26", [0.2613]) and matches("0.26", [0.2649])
    assert not matches("0.26", [0.2651]) and not matches("0.26", [0.2549])
    assert matches("6.0", [6.04]) and not matches("6.0", [6.1])
    assert matches("64", [0.64]) and matches("1,746", [1746.0])
    assert not matches("1,745", [1746.0])
    assert matches("1,700", [1746.0], approx=True) and not matches("1,400", [1746.0], True)


def test_a_drifted_number_fails_and_the_output_one_passes():
    out = "translation error 2.5 -> 6.1 cm, rotation 0.26 deg"
    bad = unsourced_numbers(_nb("The error grows from 2.5 to 6.0 cm, and 0.25° of rotation.",
                                out))
    assert [q for _, q, _ in bad] == ["6.0", "0.25"]
    assert not unsourced_numbers(_nb("The error grows from 2.5 to 6.1 cm (0.26°).", out))


def test_a_sourced_number_is_not_checked_and_an_unsourced_one_is():
    out = "nothing"
    assert not unsourced_numbers(_nb("The paper reports IDR 0.39 and 0.60.", out))
    assert not unsourced_numbers(_nb(
        "On 400 frames (`python tests/bench/detector_recall.py`) it flags 0.74.", out))
    assert not unsourced_numbers(_nb("The record (`results/ablation.md`) says 0.241.", out))
    # The source must be in the same sentence: the next one is checked.
    bad = unsourced_numbers(_nb("The paper reports 0.39. Ours is 0.41.", out))
    assert [q for _, q, _ in bad] == ["0.41"]
    # A citation's year is not a measurement; a number after it in the sentence still is.
    cited = unsourced_numbers(_nb("ENet (Paszke et al. 2016) weighs classes by 1.02.", out))
    assert [q for _, q, _ in cited] == ["1.02"]
    # A code span that is not a command or a file is not a source.
    assert [q for _, q, _ in unsourced_numbers(_nb("`d_th` gives 0.83 here.", out))] == ["0.83"]


def test_what_is_not_prose_is_not_checked():
    cells = prose_numbers("## 10. Heading\n\n*Time: 45 minutes.*\n\nUse `sigma=12.5` and "
                          "$\\sigma = 17.3$ [link](https://x.org/v2.35), two rows, 7 px.")
    assert cells == []
    # the package's parameter defaults are known numbers: d_th = 0.4 m
    assert not unsourced_numbers(_nb("A breakpoint needs a jump of 0.4 m.", "nothing"))
    # a number the chapter sets in its code
    assert not unsourced_numbers(_nb("Here 200 steps.", "nothing", code="STEPS = 200"))
