"""Generate synthetic sequences in the Small Obstacle Dataset layout, with exact ground truth.

Each sequence folder holds the dataset's own files (read by
:func:`smallobs_lite.data.load_sequence` unchanged) plus a ``ground_truth/`` folder that
the real dataset does not have::

    <split>/<sequence>/
      calib.json                      true T_cam_lidar and a coarse T_cam_lidar_coarse
      image/%010d.png                 1280x720 RGB
      labels/%010d.png                0 off-road, 1 road, 2..9 obstacle kinds
      velodyne/%010d.npy              float32 (N, 5) x, y, z, intensity, ring
      odometry/%010d.npy              [tx, ty, tz, qx, qy, qz, qw]: a noisy, drifting
                                      estimate (LOAM-like), first frame = identity
      ground_truth/
        poses/%010d.npy               true T_world_lidar as [tx, ty, tz, qx, qy, qz, qw]
        instances/%010d.png           uint16 obstacle instance id per pixel (0 = none)
        lidar_labels/%010d.npy        uint16 (N, 2) per point: class label, instance id
        obstacles.json                every obstacle: kind, label, size [m], world pose
        scene.json                    generator settings: preset, seed, curbs, road, sun

Same preset and seed give byte-identical files. A sequence is written to a temporary
folder beside its destination and renamed when complete, so an interrupted run leaves
no half-written sequence.

Explained in ``notebooks/01_tour_of_the_data.ipynb``.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..data.camera import T_CAM_LIDAR_AXES, Calibration
from ..data.truth import truth_path
from ..files import atomic_write_bytes, encode_image, save_npy
from ..geometry import matrix_to_quat, se3, se3_inverse, so3_exp
from .rig import COURSE_RIG, RIG_HEIGHT_SPREAD, RIGS
from .sensors import VLP16, render_camera, simulate_vlp16
from .world import OBSTACLE_KINDS, build_world

__all__ = ["SequenceSpec", "PRESETS", "generate", "generate_sequence", "write_manifest",
           "verify_manifest", "GENERATOR_VERSION", "lidar_only_scans"]

GENERATOR_VERSION = "4"
FRAME_DT = 0.1  # [s], one VLP-16 turn at 10 Hz


@dataclass(frozen=True)
class SequenceSpec:
    """One sequence of a preset."""

    split: str
    name: str
    frames: int
    curbs: bool
    curvy: bool
    image_ext: str = ".png"
    rig: str = COURSE_RIG  # a key of smallobs_lite.synth.rig.RIGS
    label_stride: int = 1  # labels/ holds every label_stride-th frame (from frame 0)
    #: Sequences of one preset and seed with the same vehicle share its camera, its true
    #: T_cam_lidar and its coarse calibration, as the recordings of one car do (the paper
    #: refines the extrinsics once, on training frames). None: a camera of its own.
    vehicle: str | None = "car"

    def __post_init__(self):
        _check_rig(self.rig, f"{self.name}: rig")
        if self.vehicle is not None and (not isinstance(self.vehicle, str) or
                                         not self.vehicle):
            raise ValueError(f"{self.name}: vehicle must be a non-empty name or None, got "
                             f"{self.vehicle!r}")
        if isinstance(self.label_stride, bool) or not isinstance(self.label_stride, int) \
                or self.label_stride < 1:
            raise ValueError(f"{self.name}: label_stride must be a positive integer, got "
                             f"{self.label_stride!r}")


def _check_rig(rig: str, what: str) -> None:
    if rig not in RIGS:
        raise ValueError(f"{what}: unknown rig {rig!r} (choose from {', '.join(RIGS)})")


def _course(n_train=8, n_val=4, n_test=6, frames=50) -> tuple[SequenceSpec, ...]:
    # Validation and test label every other frame (0.1 s apart, 0.5-1 m of travel):
    # neighbouring labelled frames would be near-duplicates that add no evidence.
    specs = []
    for split, n in (("train", n_train), ("val", n_val), ("test", n_test)):
        for i in range(n):
            curbs = i % 2 == 0
            specs.append(SequenceSpec(split, f"syn_{split}_{i:02d}_{'curb' if curbs else 'flat'}",
                                      frames if split == "train" else frames - 10, curbs,
                                      curvy=i % 3 != 1,
                                      label_stride=1 if split == "train" else 2))
    return tuple(specs)


#: Named sets of sequences. ``samples`` is what data_samples/ holds (about 29 MB);
#: ``course`` is the larger set for the training chapter, generated into the cache on first
#: use; ``tiny`` is for tests.
PRESETS: dict[str, tuple[SequenceSpec, ...]] = {
    "samples": (
        SequenceSpec("train", "syn_train_curb", 8, True, True),
        SequenceSpec("val", "syn_val_flat", 8, False, False),
        SequenceSpec("test", "syn_test_curb", 12, True, True),
        SequenceSpec("test", "syn_test_flat", 12, False, True),
    ),
    "course": _course(),
    "tiny": (SequenceSpec("test", "syn_tiny", 3, True, True),),
}


@dataclass
class SynthTiming:
    """Seconds per frame of each generator step (raycast, shading, writing, total), one
    entry a frame; ``generate(..., timing=SynthTiming())`` fills it (``bench synth``)."""

    raycast: list[float] = field(default_factory=list)
    shading: list[float] = field(default_factory=list)
    writing: list[float] = field(default_factory=list)
    total: list[float] = field(default_factory=list)


def _remove_stale(dest: Path) -> None:
    """Remove what an earlier run killed outright (no except clause ran: SIGKILL, power)
    left beside ``dest``: ``.tmp-<name>-<pid>`` folders whose process no longer runs.
    POSIX only (signal 0 asks whether a process exists; on Windows os.kill terminates)."""
    if os.name != "posix":
        return
    for p in dest.parent.glob(f".tmp-{dest.name}-*"):
        pid = p.name.rsplit("-", 1)[-1]
        if not pid.isdigit() or int(pid) == os.getpid():
            continue
        try:
            os.kill(int(pid), 0)  # still running (another generator): leave it
        except ProcessLookupError:
            shutil.rmtree(p, ignore_errors=True)
        except (PermissionError, OSError):
            pass


def _odometry_vector(T: np.ndarray) -> np.ndarray:
    return np.concatenate([T[:3, 3], matrix_to_quat(T[:3, :3])])


def _rot_zyx(yaw, pitch, roll) -> np.ndarray:
    return so3_exp([0, 0, yaw]) @ so3_exp([0, pitch, 0]) @ so3_exp([roll, 0, 0])


def _camera(rng: np.random.Generator):
    """True intrinsics/extrinsics of the ZED-like camera and a coarse extrinsic estimate."""
    f = rng.uniform(690, 710)
    K = np.array([[f, 0, 640 + rng.uniform(-8, 8)], [0, f, 360 + rng.uniform(-8, 8)], [0, 0, 1]])
    # Camera 20-30 cm ahead of and 35-50 cm below the LiDAR, pitched 1.5-3 deg down.
    c = np.array([rng.uniform(0.2, 0.3), rng.uniform(-0.08, 0.08), -rng.uniform(0.35, 0.5)])
    tilt = so3_exp([rng.uniform(np.radians(1.5), np.radians(3.0)),   # about camera x: down
                    rng.uniform(-0.01, 0.01), rng.uniform(-0.006, 0.006)])
    R = tilt @ T_CAM_LIDAR_AXES[:3, :3]
    T_true = se3(R, -R @ c)
    # A marker calibration is off by 0.5-2 deg and 2-10 cm in a random direction.
    ax = rng.normal(size=3)
    tr = rng.normal(size=3)
    err = se3(so3_exp(ax / np.linalg.norm(ax) * np.radians(rng.uniform(0.5, 2.0))),
              tr / np.linalg.norm(tr) * rng.uniform(0.02, 0.10))
    return K, T_true, err @ T_true


def _mount(rng: np.random.Generator, rig: str) -> tuple[float, float]:
    """The sequence's LiDAR height [m] and pitch [rad, positive = nose down] for ``rig``."""
    height, tilt_deg = RIGS[rig]
    return (float(rng.uniform(height - RIG_HEIGHT_SPREAD, height + RIG_HEIGHT_SPREAD)),
            float(-np.radians(tilt_deg)))


def _trajectory(rng: np.random.Generator, frames: int, s_start: float):
    """Arc length, lateral offset and speed per frame (5-10 m/s, slowly varying)."""
    v0 = rng.uniform(5.5, 9.5)
    v = np.clip(v0 + 0.8 * np.sin(np.arange(frames) * 0.07 + rng.uniform(0, 6)), 5, 10)
    s = s_start + np.concatenate([[0], np.cumsum(v[:-1] * FRAME_DT)])
    lateral = 1.6 + 0.25 * np.sin(np.arange(frames) * 0.05 + rng.uniform(0, 6))
    return s, lateral, v


def _rig_calibration(spec: SequenceSpec, rng, seed: int, preset: str) -> Calibration:
    """The sequence's camera and extrinsics: drawn from ``rng``, or, for a sequence of a
    named vehicle, from the vehicle's own stream (every sequence of it shares one rig)."""
    if spec.vehicle is None:
        K, T_cam_lidar, T_coarse = _camera(rng)
    else:
        vkey = int.from_bytes(hashlib.sha256(f"vehicle:{spec.vehicle}".encode()).digest()[:4],
                              "little")
        K, T_cam_lidar, T_coarse = _camera(np.random.default_rng([seed, vkey]))
    return Calibration(K=K, T_cam_lidar=T_cam_lidar, width=1280, height=720,
                       T_cam_lidar_coarse=T_coarse,
                       source=f"smallobs_lite synthetic world (preset {preset}, seed {seed}, "
                              f"vehicle {spec.vehicle or spec.name}): T_cam_lidar is exact; "
                              "T_cam_lidar_coarse is perturbed")


class _Odometry:
    """LOAM-like odometry: each frame's true motion, scaled, noisy and with a drifting
    yaw, accumulated from the first frame (the identity)."""

    def __init__(self, rng: np.random.Generator):
        self.rng = rng
        self.pose = np.eye(4)
        self.yaw_bias = rng.normal(0, np.radians(0.03))
        self.scale_err = 1.0 + rng.normal(0, 0.01)
        self.prev_true = None

    def step(self, T_true: np.ndarray) -> np.ndarray:
        """The odometry pose of the frame whose true pose is ``T_true``."""
        rng = self.rng
        if self.prev_true is not None:
            d = se3_inverse(self.prev_true) @ T_true
            dn = se3(so3_exp([rng.normal(0, np.radians(0.02)),
                              rng.normal(0, np.radians(0.02)),
                              self.yaw_bias + rng.normal(0, np.radians(0.08))]) @ d[:3, :3],
                     d[:3, 3] * self.scale_err + rng.normal(0, 0.01, 3))
            self.pose = self.pose @ dn
        self.prev_true = T_true
        return self.pose


def _scene_record(spec: SequenceSpec, world, preset: str, seed: int, n: int, mount, tilt,
                  speed) -> dict:
    """``ground_truth/scene.json``: how the sequence was made."""
    return {
        "generator_version": GENERATOR_VERSION, "preset": preset, "seed": seed,
        "sequence": spec.name, "split": spec.split, "frames": n, "frame_dt_s": FRAME_DT,
        "curbs": spec.curbs, "curb_height_m": round(world.curb_height, 4),
        "curvy": spec.curvy, "road_width_m": round(world.route.width, 4),
        "rig": spec.rig, "vehicle": spec.vehicle, "lidar_height_m": round(float(mount), 4),
        "lidar_tilt_deg": round(float(-np.degrees(tilt)), 4),
        "label_stride": spec.label_stride,
        "lighting": {"ambient": round(world.ambient, 4), "direct": round(world.direct, 4),
                     "exposure": round(world.exposure, 4)},
        "sun_direction": np.round(world.sun, 4).tolist(),
        "speed_m_s": np.round(speed, 3).tolist(),
        "obstacle_kinds": {str(2 + i): k["name"] for i, k in enumerate(OBSTACLE_KINDS)},
    }


def generate_sequence(spec: SequenceSpec, dest: Path, seed: int, preset: str,
                      frames: int | None = None, timing: SynthTiming | None = None,
                      progress=None) -> Path:
    """Render and write one sequence to ``dest`` (atomically: temp folder, then rename)."""
    n = spec.frames if frames is None else frames
    key = int.from_bytes(hashlib.sha256(spec.name.encode()).digest()[:4], "little")
    rng = np.random.default_rng([seed, key])
    s_start = 8.0
    s, lateral, speed = _trajectory(rng, n, s_start)
    world = build_world(rng, length=float(s[-1]) + 75.0, curbs=spec.curbs, curvy=spec.curvy,
                        ego_s_range=(float(s[0]), float(s[-1])), ego_lateral=float(lateral[0]))
    calib = _rig_calibration(spec, rng, seed, preset)
    K, T_lidar_cam = calib.K, se3_inverse(calib.T_cam_lidar)
    mount, tilt = _mount(rng, spec.rig)
    frame_rng = np.random.default_rng([seed, key, 1])

    tmp = dest.parent / f".tmp-{dest.name}-{os.getpid()}"
    _remove_stale(dest)
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir(parents=True)
    # Frames are encoded and written on a second thread while the next one renders (PNG
    # encoding and file writes release the interpreter); at most two wait, and a write
    # error surfaces at the next frame. The bytes are the same as written inline.
    writer = ThreadPoolExecutor(max_workers=1, thread_name_prefix="smallobs-write")
    pending: list = []
    try:
        calib.save(tmp / "calib.json")
        odometry = _Odometry(frame_rng)
        for k in range(n):
            t_frame = time.perf_counter()
            (xy,), (heading,) = world.route.at([s[k]], lateral[k])
            pitch = np.radians(0.3) * np.sin(k * 0.9) + frame_rng.normal(0, np.radians(0.05))
            roll = np.radians(0.2) * np.sin(k * 0.7) + frame_rng.normal(0, np.radians(0.05))
            T_true = se3(_rot_zyx(heading, pitch + tilt, roll), [xy[0], xy[1], mount])
            odo = odometry.step(T_true)
            tim: dict[str, float] = {}
            t_ray = time.perf_counter()
            scan = simulate_vlp16(world, T_true, frame_rng, VLP16())
            t_lidar = time.perf_counter() - t_ray
            cam = render_camera(world, T_true @ T_lidar_cam, K, 1280, 720, timings=tim)
            pending.append(writer.submit(_write_frame, tmp, k, spec.image_ext, cam, scan,
                                         _odometry_vector(odo), _odometry_vector(T_true),
                                         timing, labelled=k % spec.label_stride == 0))
            while len(pending) > 2:
                pending.pop(0).result()
            if timing is not None:
                timing.raycast.append(tim["raycast"] + t_lidar)
                timing.shading.append(tim["shading"])
                timing.total.append(time.perf_counter() - t_frame)
            if progress is not None:
                progress.update(1)
        for f in pending:
            f.result()
        obstacles = [o.to_dict() for o in world.obstacles]
        atomic_write_bytes(truth_path(tmp, "obstacles"),
                           (json.dumps(obstacles, indent=1) + "\n").encode())
        scene = _scene_record(spec, world, preset, seed, n, mount, tilt, speed)
        atomic_write_bytes(truth_path(tmp, "scene"),
                           (json.dumps(scene, indent=1) + "\n").encode())
        old = None
        if dest.exists():
            old = dest.parent / f".old-{dest.name}-{os.getpid()}"
            os.replace(dest, old)
        os.replace(tmp, dest)
        if old is not None:
            shutil.rmtree(old)
    except BaseException:
        try:
            writer.shutdown(wait=True, cancel_futures=True)  # nothing writes into tmp now
        finally:  # even if a second Ctrl-C lands while the last write finishes
            shutil.rmtree(tmp, ignore_errors=True)
        raise
    finally:
        writer.shutdown(wait=True)
    return dest


def _write_frame(tmp: Path, k: int, image_ext: str, cam, scan, odometry, true_pose,
                 timing: SynthTiming | None, labelled: bool = True) -> None:
    t0 = time.perf_counter()
    name = f"{k:010d}"
    atomic_write_bytes(tmp / "image" / f"{name}{image_ext}", encode_image(cam.image, image_ext))
    if labelled:
        atomic_write_bytes(tmp / "labels" / f"{name}.png", encode_image(cam.label))
    save_npy(tmp / "velodyne" / f"{name}.npy", scan.points)
    save_npy(tmp / "odometry" / f"{name}.npy", odometry)
    save_npy(truth_path(tmp, "poses", k), true_pose)
    atomic_write_bytes(truth_path(tmp, "instances", k), encode_image(cam.instance))
    save_npy(truth_path(tmp, "lidar_labels", k),
             np.column_stack([scan.label, scan.instance]).astype(np.uint16))
    if timing is not None:
        timing.writing.append(time.perf_counter() - t0)


def _check_out(out: Path, overwrite: bool) -> Path:
    out = Path(out).expanduser().resolve()
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out}: exists and is not a folder")
    if out.exists() and any(p for p in out.iterdir() if p.name not in ("README.md",)):
        if not overwrite:
            raise FileExistsError(f"--out {out}: folder exists and is not empty "
                                  "(pass --overwrite to replace its sequences)")
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / f".write-test-{os.getpid()}"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise PermissionError(f"--out {out}: not writable ({exc.strerror})") from None
    return out


def generate(out, preset: str = "samples", seed: int = 0, frames: int | None = None,
             overwrite: bool = False, progress: bool = True, timing: SynthTiming | None = None
             ) -> list[Path]:
    """Generate every sequence of ``preset`` under ``out/{train,val,test}/`` + a manifest.

    Parameters
    ----------
    out : destination folder; must be empty or absent unless ``overwrite``.
    preset : a key of :data:`PRESETS`.
    seed : the same seed gives byte-identical files.
    frames : override the number of frames of every sequence (>= 1).
    overwrite : replace existing sequences of the same names.
    progress : show a tqdm progress bar (frames).
    """
    if preset not in PRESETS:
        raise ValueError(f"--preset: unknown preset {preset!r} (choose from "
                         f"{', '.join(sorted(PRESETS))})")
    if frames is not None and (isinstance(frames, bool) or int(frames) < 1):
        raise ValueError(f"--frames: must be a positive number of frames, got {frames}")
    if isinstance(seed, bool) or int(seed) < 0:
        raise ValueError(f"--seed: must be a non-negative integer, got {seed}")
    out = _check_out(Path(out), overwrite)
    specs = PRESETS[preset]
    total = sum(s.frames if frames is None else frames for s in specs)
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=total, desc=f"synth {preset}", unit="frame")
    paths = []
    try:
        for spec in specs:
            dest = out / spec.split / spec.name
            dest.parent.mkdir(parents=True, exist_ok=True)
            paths.append(generate_sequence(spec, dest, int(seed), preset, frames, timing, bar))
    finally:
        if bar is not None:
            bar.close()
    write_manifest(out)
    return paths


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _data_files(root: Path) -> list[Path]:
    return sorted(p for p in root.rglob("*") if p.is_file() and p.name not in
                  ("MANIFEST.sha256", "README.md") and not any(
                      part.startswith(".") for part in p.relative_to(root).parts))


def write_manifest(root) -> Path:
    """Write ``MANIFEST.sha256`` (``sha256  relative/path`` lines, sorted) for a data folder."""
    root = Path(root)
    lines = [f"{_sha256(p)}  {p.relative_to(root).as_posix()}" for p in _data_files(root)]
    path = root / "MANIFEST.sha256"
    atomic_write_bytes(path, ("\n".join(lines) + "\n").encode())
    return path


def verify_manifest(root) -> list[str]:
    """Problems found checking ``root`` against its MANIFEST.sha256 (empty list: all good)."""
    root = Path(root)
    man = root / "MANIFEST.sha256"
    if not man.is_file():
        return [f"{man}: missing"]
    want = {}
    for line in man.read_text().splitlines():
        digest, rel = line.split("  ", 1)
        want[rel] = digest
    have = {p.relative_to(root).as_posix(): p for p in _data_files(root)}
    problems = [f"missing: {rel}" for rel in sorted(set(want) - set(have))]
    problems += [f"not in manifest: {rel}" for rel in sorted(set(have) - set(want))]
    problems += [f"sha256 differs: {rel}" for rel in sorted(set(want) & set(have))
                 if _sha256(have[rel]) != want[rel]]
    return problems


def lidar_only_scans(seed: int = 1000, sequences: int = 6, frames: int = 30, stride: int = 2,
                     progress: bool = False, rig: str = COURSE_RIG
                     ) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """VLP-16 scans with per-point labels from fresh synthetic scenes, without the camera.

    LiDAR-only simulation costs a few milliseconds a scan, so a LiDAR classifier (the
    Conv-1D baseline) can train on a few hundred scans without any image being rendered.
    Use a seed no sample or course preset uses (the presets use 0 by default) so that
    training scenes never coincide with evaluation scenes.

    Returns
    -------
    scans : list of (N_i, 5) float32; labels : list of (N_i,) uint8 class labels.
    """
    _check_rig(rig, "rig")
    scans, labels = [], []
    it = range(sequences)
    if progress:
        from tqdm.auto import tqdm

        it = tqdm(it, desc="LiDAR scenes", unit="scene")
    for i in it:
        rng = np.random.default_rng([seed, i])
        n = frames * stride
        s, lateral, _ = _trajectory(rng, n, 8.0)
        world = build_world(rng, length=float(s[-1]) + 75.0, curbs=bool(i % 2 == 0),
                            curvy=bool(i % 3 != 1), ego_s_range=(float(s[0]), float(s[-1])),
                            ego_lateral=float(lateral[0]), shadows=False)
        mount, tilt = _mount(rng, rig)
        for k in range(0, n, stride):
            (xy,), (heading,) = world.route.at([s[k]], lateral[k])
            T = se3(_rot_zyx(heading, tilt + rng.normal(0, 0.004), rng.normal(0, 0.003)),
                    [xy[0], xy[1], mount])
            scan = simulate_vlp16(world, T, rng, VLP16())
            scans.append(scan.points)
            labels.append(scan.label)
    return scans, labels
