"""Write a course notebook from a plain-text script with ``# %% [markdown]`` / ``# %%`` cells.

Usage: python tools/make_notebook.py SOURCE.py notebooks/NN_name.ipynb

The notebook is the source of truth once written; this only saves hand-editing JSON
when a chapter is first drafted.
"""

import sys
from pathlib import Path

import nbformat


def convert(src: Path, dst: Path) -> None:
    cells, kind, buf = [], None, []

    def flush():
        if kind is None:
            return
        text = "\n".join(buf).strip("\n")
        if kind == "md":
            lines = [ln[2:] if ln.startswith("# ") else ln.lstrip("#") for ln in text.splitlines()]
            cells.append(nbformat.v4.new_markdown_cell("\n".join(lines)))
        else:
            cells.append(nbformat.v4.new_code_cell(text))

    for line in src.read_text().splitlines():
        if line.startswith("# %% [markdown]"):
            flush()
            kind, buf = "md", []
        elif line.startswith("# %%"):
            flush()
            kind, buf = "code", []
        else:
            buf.append(line)
    flush()
    nb = nbformat.v4.new_notebook(cells=cells)
    nb.metadata["kernelspec"] = {
        "name": "python3", "display_name": "Python 3", "language": "python",
    }
    nb.metadata["language_info"] = {"name": "python"}
    dst.write_text(nbformat.writes(nb))


if __name__ == "__main__":
    convert(Path(sys.argv[1]), Path(sys.argv[2]))
