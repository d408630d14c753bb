"""The course data set: generated once into the cache folder, then reused.

Explained in ``notebooks/06_training_a_4_channel_segmenter.ipynb``.
"""

from __future__ import annotations

from pathlib import Path

from ..data.paths import cache_root

__all__ = ["course_data"]


def course_data(preset: str = "course", seed: int = 0, progress: bool = True) -> Path:
    """The root of the generated course data set, generating it on first use.

    A complete earlier generation (its MANIFEST.sha256 present) by the same generator
    version is reused as is; one by another version is replaced (its worlds differ).
    Callers in other processes (two notebooks opened at once, the test suite's workers)
    wait on a lock file beside the set while one of them generates it, then reuse it.
    """
    from filelock import FileLock, Timeout

    root = cache_root() / f"{preset}-seed{seed}"
    root.parent.mkdir(parents=True, exist_ok=True)
    lock = FileLock(str(root.parent / f".{root.name}.lock"))
    try:
        lock.acquire(timeout=0)
    except Timeout:
        print(f"{root}: another process is generating it; waiting for it to finish")
        lock.acquire()
    try:
        return _generate_once(root, preset, seed, progress)
    finally:
        lock.release()


def _generate_once(root: Path, preset: str, seed: int, progress: bool) -> Path:
    from .generate import GENERATOR_VERSION, generate

    if (root / "MANIFEST.sha256").is_file():
        found = _generator_version(root)
        if found == GENERATOR_VERSION:
            return root
        print(f"{root}: made by generator version {found}, this is version "
              f"{GENERATOR_VERSION}: generating it again")
        import shutil

        # The folder is this package's cache of that preset: none of it is kept, so that
        # no sequence of the old version survives beside the new ones.
        shutil.rmtree(root)
    generate(root, preset=preset, seed=seed, overwrite=True, progress=progress)
    return root


def _generator_version(root: Path) -> str | None:
    """The generator version recorded in a generated set's first scene.json (None: none)."""
    import json

    for scene in sorted(root.glob("*/*/ground_truth/scene.json")):
        try:
            return str(json.loads(scene.read_text()).get("generator_version"))
        except (OSError, ValueError):
            return None
    return None
