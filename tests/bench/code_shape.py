"""The package's shape, as a maintainer reviews it: per package its longest file and its
longest function, the functions over 80 lines (with their docstring, and without it), and
the numeric literal defaults (function arguments and dataclass fields) outside
``params.py``, where the method's parameters live. The exercise stubs are left out.

Usage::

    python tests/bench/code_shape.py            # this checkout
    python tests/bench/code_shape.py DIR        # another checkout (a git worktree)
    python tests/bench/code_shape.py --list     # also every literal default

Reads the files as text (``ast``): nothing is imported or run.
"""

from __future__ import annotations

import argparse
import ast
from pathlib import Path

LONG = 80  # lines


def _is_number(node) -> bool:
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub):
        node = node.operand
    return isinstance(node, ast.Constant) and isinstance(node.value, (int, float)) \
        and not isinstance(node.value, bool)


def _docstring_lines(node) -> int:
    body = node.body
    if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant) \
            and isinstance(body[0].value.value, str):
        return body[0].end_lineno - body[0].lineno + 1
    return 0


def _literal_defaults(rel: Path, tree) -> list[str]:
    out = []
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            a = node.args
            pos = a.posonlyargs + a.args
            pairs = list(zip(pos[len(pos) - len(a.defaults):], a.defaults, strict=True))
            pairs += [(k, d) for k, d in zip(a.kwonlyargs, a.kw_defaults, strict=True)
                      if d is not None]
            out += [f"{rel}:{node.lineno} {node.name}({arg.arg}={ast.unparse(d)})"
                    for arg, d in pairs if _is_number(d)]
        if isinstance(node, ast.ClassDef) and any("dataclass" in ast.unparse(dec)
                                                  for dec in node.decorator_list):
            out += [f"{rel}:{st.lineno} {node.name}.{ast.unparse(st.target)}="
                    f"{ast.unparse(st.value)}" for st in node.body
                    if isinstance(st, ast.AnnAssign) and st.value is not None
                    and _is_number(st.value)]
    return out


def shape(root: Path) -> dict:
    """``{"packages": {name: (file lines, file, function lines, function)}, "long":
    [(lines, code lines, function)], "literals": [...]}`` of ``root/smallobs_lite``."""
    pkg = root / "smallobs_lite"
    if not pkg.is_dir():
        raise SystemExit(f"{root}: no smallobs_lite/ folder")
    packages: dict = {}
    long, literals = [], []
    for f in sorted(pkg.rglob("*.py")):
        rel = f.relative_to(pkg)
        if "exercises" in rel.parts:
            continue
        name = rel.parts[0] if len(rel.parts) > 1 else rel.stem
        text = f.read_text()
        tree = ast.parse(text)
        row = packages.setdefault(name, [0, "", 0, ""])
        n = len(text.splitlines())
        if n > row[0]:
            row[0], row[1] = n, str(rel)
        for node in ast.walk(tree):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                lines = node.end_lineno - node.lineno + 1
                if lines > row[2]:
                    row[2], row[3] = lines, f"{rel}:{node.name}"
                if lines > LONG:
                    long.append((lines, lines - _docstring_lines(node), f"{rel}:{node.name}"))
        if rel.name != "params.py":
            literals += _literal_defaults(rel, tree)
    return {"packages": packages, "long": sorted(long, reverse=True), "literals": literals}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("root", nargs="?", default=str(Path(__file__).resolve().parents[2]))
    ap.add_argument("--list", action="store_true", help="list every literal default")
    args = ap.parse_args()
    s = shape(Path(args.root).expanduser().resolve())
    print(f"{'package':<12} {'longest file':<34} {'lines':>5}  {'longest function':<44} "
          f"{'lines':>5}")
    for name, (n, f, m, fn) in sorted(s["packages"].items()):
        print(f"{name:<12} {f:<34} {n:>5}  {fn:<44} {m:>5}")
    code_long = sum(c > LONG for _, c, _ in s["long"])
    print(f"\nfunctions over {LONG} lines: {len(s['long'])} ({code_long} of them over {LONG} "
          "without their docstring)")
    for n, c, fn in s["long"]:
        print(f"  {n:>4} lines ({c:>3} without the docstring)  {fn}")
    print(f"\nnumeric literal defaults outside params.py: {len(s['literals'])}")
    if args.list:
        print("\n".join(f"  {x}" for x in s["literals"]))


if __name__ == "__main__":
    main()
