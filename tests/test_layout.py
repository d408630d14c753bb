"""The package's shape: imports only go down the stages, never in a circle, and the
optional dependencies stay optional."""

from __future__ import annotations

import ast
import importlib
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

import smallobs_lite

ROOT = Path(smallobs_lite.__file__).resolve().parent
#: The stages in import order: a module may import its own group and the groups above it.
LAYERS = [
    {"_blas", "_malloc", "params", "optional", "files", "geometry", "cpu"},
    {"data"},
    {"lidar"},
    {"maps"},
    {"pipeline"},
    {"evaluation"},
    {"extrinsics", "segmenter"},
    {"synth"},
    {"ablation"},
    {"course"},
    {"bench", "cli", "report", "__main__", "__init__"},
]
RANK = {g: i for i, layer in enumerate(LAYERS) for g in layer}


def _modules() -> dict[str, Path]:
    out = {}
    for f in ROOT.rglob("*.py"):
        parts = list(f.relative_to(ROOT.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = f
    return out


def import_graph() -> dict[str, set[str]]:
    """Module -> package modules it imports, at any level (function bodies included)."""
    mods = _modules()
    edges: dict[str, set[str]] = defaultdict(set)
    for name, f in mods.items():
        base = name.split(".") if f.name == "__init__.py" else name.split(".")[:-1]
        for node in ast.walk(ast.parse(f.read_text())):
            targets = []
            if isinstance(node, ast.ImportFrom):
                if node.level:
                    b = base[: len(base) - node.level + 1]
                    mod = ".".join(b + ([node.module] if node.module else []))
                else:
                    mod = node.module or ""
                targets = [mod] + [f"{mod}.{a.name}" for a in node.names]
            elif isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            edges[name] |= {t for t in targets if t in mods and t != name}
    return edges


def _group(mod: str) -> str:
    parts = mod.split(".")
    return "__init__" if len(parts) == 1 else parts[1]


def test_every_module_belongs_to_a_layer():
    assert {_group(m) for m in _modules()} <= set(RANK)


def test_no_import_circle():
    edges = import_graph()
    seen, stack, cycles = {}, [], []

    def visit(v):
        seen[v] = "open"
        stack.append(v)
        for w in sorted(edges[v]):
            if seen.get(w) == "open":
                cycles.append(stack[stack.index(w):] + [w])
            elif w not in seen:
                visit(w)
        stack.pop()
        seen[v] = "done"

    for v in sorted(_modules()):
        if v not in seen:
            visit(v)
    assert not cycles, cycles


def test_imports_only_go_down_the_stages():
    bad = [f"{a} -> {b}" for a, bs in import_graph().items() for b in bs
           if RANK[_group(b)] > RANK[_group(a)]]
    assert not bad, bad


def private_imports() -> list[str]:
    """``module -> package.module._name`` for every private name (one leading underscore)
    a module imports from another package group (``lidar`` from ``segmenter``...)."""
    out = []
    for name, f in _modules().items():
        base = name.split(".") if f.name == "__init__.py" else name.split(".")[:-1]
        for node in ast.walk(ast.parse(f.read_text())):
            if not isinstance(node, ast.ImportFrom):
                continue
            if node.level:
                b = base[: len(base) - node.level + 1]
                mod = ".".join(b + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            if not mod.startswith("smallobs_lite") or _group(mod) == _group(name):
                continue
            out += [f"{name} -> {mod}.{a.name}" for a in node.names
                    if a.name.startswith("_") and not a.name.startswith("__")]
    return out


def test_every_package_import_names_a_module_that_exists():
    """A relative import in a function body runs only when called: one that climbs the
    wrong number of levels (after a module became a package) must fail here, not in a
    chapter."""
    mods = _modules()
    bad = []
    for name, f in mods.items():
        base = name.split(".") if f.name == "__init__.py" else name.split(".")[:-1]
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.ImportFrom) and node.level:
                b = base[: len(base) - node.level + 1]
                mod = ".".join(b + ([node.module] if node.module else []))
                if mod not in mods:
                    bad.append(f"{name}:{node.lineno} from {'.' * node.level}"
                               f"{node.module or ''} -> {mod}")
                    continue
                # Each name is an attribute of that module or one of its submodules.
                m = importlib.import_module(mod)
                bad += [f"{name}:{node.lineno} {mod}.{a.name}" for a in node.names
                        if not hasattr(m, a.name) and f"{mod}.{a.name}" not in mods]
    assert not bad, bad


def test_no_private_name_is_imported_across_packages():
    """A package's private helpers are its own: another package that needs one gets a
    public, documented name (report.py once built its network input through
    segmenter.inputs._network_input)."""
    assert private_imports() == []


def test_the_private_import_check_sees_one(tmp_path, monkeypatch):
    mods = dict(_modules())
    fake = tmp_path / "fake.py"
    fake.write_text("from ..segmenter.inputs import _secret\nfrom .ok import _mine\n")
    mods["smallobs_lite.report.fake"] = fake
    monkeypatch.setattr(sys.modules[__name__], "_modules", lambda: mods)
    assert private_imports() == ["smallobs_lite.report.fake -> "
                                 "smallobs_lite.segmenter.inputs._secret"]


def test_the_method_imports_without_the_optional_dependencies():
    """run_frame needs numpy, scipy and OpenCV only: torch, Open3D, numba, matplotlib and
    ipywidgets are not imported by ``import smallobs_lite`` or by running the stage."""
    code = ("import sys, numpy as np, smallobs_lite as s\n"
            "from smallobs_lite.data.paths import sample_sequence\n"
            "q = sample_sequence('test', 0); s.run_frame(q.read_frame(q.indices[3]), "
            "q.calibration, s.MethodParams(lidar=s.LidarParams(engine='numpy')))\n"
            "print(sorted(m for m in ('torch', 'open3d', 'numba', 'matplotlib', 'ipywidgets')"
            " if m in sys.modules))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "[]", r.stdout


#: Import name -> the pyproject extra that provides it ("" = a core dependency).
PROVIDED_BY = {"numpy": "", "scipy": "", "cv2": "", "tqdm": "", "pypcd4": "", "threadpoolctl": "",
               "torch": "torch",
               "open3d": "synth", "libusb_package": "synth", "filelock": "synth", "numba": "fast",
               "matplotlib": "course", "plotly": "course", "ipywidgets": "course",
               "IPython": "course", "nbformat": "course", "nbclient": "course"}


def test_every_third_party_import_is_declared_in_pyproject():
    """Each library the package imports is a core dependency or in the extra that the
    docstring of pyproject.toml names; a new import must be declared there too."""
    import tomllib

    meta = tomllib.loads((ROOT.parent / "pyproject.toml").read_text())["project"]
    declared = {"": meta["dependencies"], **meta["optional-dependencies"]}
    stdlib = set(sys.stdlib_module_names)
    used = set()
    for f in ROOT.rglob("*.py"):
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.Import):
                used |= {a.name.split(".")[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom) and not node.level and node.module:
                used.add(node.module.split(".")[0])
    third = sorted(u for u in used - stdlib - {"smallobs_lite"})
    unknown = [u for u in third if u not in PROVIDED_BY]
    assert not unknown, f"declare these in pyproject.toml and PROVIDED_BY: {unknown}"
    dist = {"cv2": "opencv-python-headless", "open3d": "open3d-cpu",
            "libusb_package": "libusb-package", "IPython": "ipykernel"}
    for u in third:
        name = dist.get(u, u)
        extra = PROVIDED_BY[u]
        reqs = declared[extra]
        assert any(r.lower().startswith(name.lower()) for r in reqs), (u, extra, reqs)
