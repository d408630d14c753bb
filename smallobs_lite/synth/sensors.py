"""The two simulated sensors: a Velodyne VLP-16 and a ZED-left-like pinhole camera.

VLP-16 model: 16 lasers at the firing-order elevations of
:data:`smallobs_lite.data.VLP16_FIRING_ORDER_DEG`, 1,800 firings per turn (0.2 deg steps
at 10 Hz), the head spinning clockwise seen from above (azimuth = -atan2(y, x)), points
stored one firing after another in laser order, ring = elevation order. Ranges carry
Gaussian noise (sigma 1.2 cm) and 2 mm quantisation; returns under 0.9 m or beyond 100 m,
rays that hit nothing and random drop-outs are absent, as in real clouds. The scan is
motion-compensated (all rays from one pose): a simplification, stated here once.

Camera model: an ideal pinhole (undistorted, like the ZED's rectified left image),
Lambertian shading with a sun, ray-traced shadows on the ground, world-anchored
texture so that patches look the same from frame to frame (template matching needs it).

Same data on any CPU: the ray caster's inputs (ray origins and directions, the scene's
vertices) are snapped to power-of-two grids (:func:`smallobs_lite.synth.world.snap`) and
the ray directions are rotated by products that are exact in float64, so what a ray hits
(labels, instances, LiDAR returns and ranges) does not depend on the CPU's math kernels;
only the shading's last float bits do (a grey level on a few pixels of a frame).

The shading has two engines with the same bytes: element-wise torch kernels
(``_shade_torch``, the one to read) and, where numba imports, three compiled passes over
the pixels (:mod:`smallobs_lite.synth.shade_kernel`), the default for speed.

Explained in ``notebooks/01_tour_of_the_data.ipynb``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..data.rings import VLP16_FIRING_ORDER_DEG, VLP16_LASER_TO_RING
from .world import DIRECTION_STEP, NTHREADS, POSITION_STEP_M, TEX_GROUND, World, snap

__all__ = ["VLP16", "LidarScan", "simulate_vlp16", "CameraImage", "render_camera",
           "vlp16_directions", "full_sweep"]


@dataclass(frozen=True)
class VLP16:
    """Sensor parameters (defaults from the Velodyne VLP-16 user manual: 16 lasers,
    -15 to +15 deg elevation, 10 Hz)."""

    azimuth_step_deg: float = 0.2  # 10 Hz
    range_sigma: float = 0.012  # [m]
    range_resolution: float = 0.002  # [m]
    min_range: float = 0.9  # [m]
    max_range: float = 100.0  # [m]
    dropout: float = 0.01  # random loss probability per return

    @property
    def firings(self) -> int:
        return int(round(360.0 / self.azimuth_step_deg))


def vlp16_directions(sensor: VLP16 = VLP16(), start_azimuth_deg: float = 180.0):
    """Unit ray directions in the LiDAR frame, in firing order.

    Returns
    -------
    dirs : (F * 16, 3) float64, snapped to :data:`~smallobs_lite.synth.world.DIRECTION_STEP`;
    laser : (F * 16,) laser id 0..15 (firing order); firing : (F * 16,) firing index 0..F-1.
    """
    F = sensor.firings
    az = np.radians(start_azimuth_deg + sensor.azimuth_step_deg * np.arange(F))
    el = np.radians(VLP16_FIRING_ORDER_DEG)
    A = np.repeat(-az, 16)  # clockwise spin: atan2(y, x) decreases with firing index
    E = np.tile(el, F)
    dirs = np.stack([np.cos(E) * np.cos(A), np.cos(E) * np.sin(A), np.sin(E)], axis=1)
    return snap(dirs, DIRECTION_STEP), np.tile(np.arange(16), F), np.repeat(np.arange(F), 16)


_SWEEP_CACHE: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}


def _sweep_directions(sensor: VLP16) -> tuple[np.ndarray, np.ndarray]:
    """:func:`vlp16_directions`' directions and laser ids, computed once per sensor (the
    same values; read-only): a sequence casts the same sweep from every pose."""
    key = (sensor.azimuth_step_deg,)
    hit = _SWEEP_CACHE.get(key)
    if hit is None:
        dirs, laser, _ = vlp16_directions(sensor)
        for a in (dirs, laser):
            a.setflags(write=False)
        hit = _SWEEP_CACHE[key] = (dirs, laser)
    return hit


def _snapped_pose(T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rotation and translation of a 4x4 pose snapped to the ray grids: a direction on
    the grid times this rotation is exact in float64 (22-bit by 22-bit products, sums
    below 2^2), whatever kernel or summation order computes it."""
    return snap(T[:3, :3], DIRECTION_STEP), snap(T[:3, 3], POSITION_STEP_M)


def _dot3(a, b):
    """Row-wise dot product of (N, 3) arrays in one fixed order (no CPU-chosen kernel)."""
    return a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1] + a[:, 2] * b[:, 2]


@dataclass
class LidarScan:
    """A simulated scan: points as the dataset stores them, plus per-point ground truth."""

    points: np.ndarray  # (N, 5) float32 x, y, z, intensity, ring
    label: np.ndarray  # (N,) uint8 class of the surface hit
    instance: np.ndarray  # (N,) uint16 obstacle instance id (0 = none)


def simulate_vlp16(world: World, T_world_lidar: np.ndarray, rng: np.random.Generator,
                   sensor: VLP16 = VLP16()) -> LidarScan:
    """Cast one VLP-16 sweep from pose ``T_world_lidar`` (4x4) into ``world``."""
    o3d = _o3d()
    dirs_l, laser = _sweep_directions(sensor)
    R, t = _snapped_pose(T_world_lidar)
    dirs_w = dirs_l @ R.T  # exact: see _snapped_pose
    rays = np.concatenate([np.broadcast_to(t, dirs_w.shape), dirs_w], axis=1).astype(np.float32)
    hit = world.scene.cast_rays(o3d.core.Tensor(rays), nthreads=NTHREADS)
    t_caster = hit["t_hit"].numpy().astype(np.float64)
    gid = hit["geometry_ids"].numpy().astype(np.int64)
    found = np.isfinite(t_caster)
    t_hit, normal = world.exact_hits(t, dirs_w, gid, hit["primitive_ids"].numpy().astype(
        np.int64), found, t_caster)
    gid = np.where(found, gid, world.table["miss"])
    r = t_hit + rng.normal(0.0, sensor.range_sigma, t_hit.shape)
    r = np.round(r / sensor.range_resolution) * sensor.range_resolution
    cos_inc = np.abs(_dot3(normal, dirs_w))
    refl = world.table["reflectivity"][gid]
    # Weak, grazing and far returns are lost more often than strong ones.
    p_loss = sensor.dropout + 0.4 * np.clip((np.where(found, r, 0) - 50.0) / 50.0, 0, 1) * (
        1.0 - np.clip(refl * cos_inc * 2.0, 0, 1))
    keep = found & (r >= sensor.min_range) & (r <= sensor.max_range)
    keep &= rng.random(t_hit.shape) >= p_loss
    intensity = np.clip(np.round(100.0 * refl * (0.3 + 0.7 * cos_inc)
                                 + rng.normal(0, 1.5, t_hit.shape)), 0, 255)
    xyz = dirs_l * np.where(found, r, 0.0)[:, None]  # misses (inf) are dropped by keep
    pts = np.column_stack([xyz, intensity, VLP16_LASER_TO_RING[laser]])[keep].astype(np.float32)
    return LidarScan(points=pts, label=world.table["label"][gid[keep]],
                     instance=world.table["instance"][gid[keep]])


@dataclass
class CameraImage:
    """A rendered frame: the RGB image and its exact per-pixel ground truth."""

    image: np.ndarray  # (H, W, 3) uint8 RGB
    label: np.ndarray  # (H, W) uint8
    instance: np.ndarray  # (H, W) uint16
    depth: np.ndarray  # (H, W) float32 distance along the ray [m], inf for sky


def _o3d():
    from ..optional import import_open3d

    return import_open3d()


def _sample_wrap(tile: np.ndarray, u, v) -> np.ndarray:
    """Bilinear lookup of a periodic tile.

    Parameters
    ----------
    tile : (n, n) float32 periodic tile.
    u, v : (H, W) float32 torch tensors, column and row coordinates [tile cells].

    Returns
    -------
    (H, W) float32 numpy array of the tile's values there.
    """
    import cv2

    n = float(np.float32(tile.shape[0]))
    inv = float(np.float32(1.0) / np.float32(n))

    def wrap(x):
        # Into [0, n): remap's own wrapping of far-out coordinates is slow, numpy's float
        # modulo was ~15x slower than this, torch's remainder ~2x; in torch on both cores.
        return (x - (x * inv).floor_() * n).numpy()

    return cv2.remap(tile, wrap(u), wrap(v), cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP)


_RAY_CACHE: dict[tuple, np.ndarray] = {}


def _camera_rays(K: np.ndarray, width: int, height: int) -> np.ndarray:
    """Unit ray directions in the camera frame, snapped to
    :data:`~smallobs_lite.synth.world.DIRECTION_STEP`, cached per camera: (3, H*W) float64,
    one contiguous row per axis, so that a pose rotates them row by row."""
    key = (tuple(np.round(K.ravel(), 9)), width, height)
    d = _RAY_CACHE.get(key)
    if d is None:
        u, v = np.meshgrid(np.arange(width, dtype=np.float64),
                           np.arange(height, dtype=np.float64))
        d = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u)], -1)
        d = d.reshape(-1, 3)
        d = snap(d / np.sqrt(_dot3(d, d))[:, None], DIRECTION_STEP)
        d = np.ascontiguousarray(d.T)
        if len(_RAY_CACHE) > 4:
            _RAY_CACHE.clear()
        _RAY_CACHE[key] = d
    return d


def render_camera(world: World, T_world_cam: np.ndarray, K: np.ndarray, width: int,
                  height: int, exposure: float | None = None, timings: dict | None = None
                  ) -> CameraImage:
    """Ray-trace one camera image, with labels, instance ids and depth.

    Parameters
    ----------
    world : the scene.
    T_world_cam : (4, 4) camera pose (camera optical frame -> world).
    K : (3, 3) intrinsics [px]; pixel (i, j) is centred on (u, v) = (i, j).
    width, height : image size [px].
    exposure : overall brightness factor (None: the world's, drawn per sequence).
    timings : optional dict that receives "raycast" and "shading" seconds.
    """
    from ..optional import torch_threads

    # The shading uses every core of this process even where ``sol.setup()`` fixed torch
    # to one thread for the networks (a chapter that makes the course data in its
    # kernel). The same count gives the same image; another count can move a grey level
    # on a pixel or so of a frame: torch's power rounds the last bit of a few values
    # otherwise on the scalar tail of each thread's share than on its vector path
    # (within the bound the cross-CPU rule allows images, synth.compare).
    with torch_threads(NTHREADS):
        return _render_camera(world, T_world_cam, K, width, height, exposure, timings)


def _shadowed(world, diffuse, ground_hits, obstacle_hits, px, py, pz, sun, height: int,
              width: int):
    """The Lambert term with the sequence's shadows: on the ground, from its
    sun-visibility map; on obstacles, by one shadow ray per pixel."""
    import torch

    on_ground = ground_hits & (pz < world.curb_height + 0.03)
    inv = 1.0 / world.shadow_cell
    u = ((px - world.shadow_origin[0]) * inv).reshape(height, width).numpy()
    v = ((py - world.shadow_origin[1]) * inv).reshape(height, width).numpy()
    lit = torch.from_numpy(_sample_grid(world.shadow, u, v)).reshape(-1)
    diffuse = torch.where(on_ground, diffuse * lit, diffuse)
    # An obstacle in a building's shadow is dark too: one shadow ray per obstacle
    # pixel (a few thousand), towards the sun. It starts 1 m along the ray, above any
    # obstacle (sun >= 30 deg up, obstacles <= 0.5 m), so that it sees what shades the
    # obstacle, not the obstacle itself (the Lambert term has its own side).
    sel = torch.nonzero(obstacle_hits).reshape(-1)
    if len(sel):
        origin = torch.stack([px[sel], py[sel], pz[sel]], 1) + 1.0 * sun
        srays = torch.cat([origin, sun.expand_as(origin)], 1).numpy()
        occ = world.scene.test_occlusions(_o3d_tensor(srays), nthreads=NTHREADS).numpy()
        diffuse[sel] = diffuse[sel] * torch.from_numpy((~occ).astype(np.float32))
    return diffuse


def _render_camera(world, T_world_cam, K, width, height, exposure, timings) -> CameraImage:
    import time

    import cv2

    o3d = _o3d()
    t0 = time.perf_counter()
    R, t = _snapped_pose(T_world_cam)
    t = t.astype(np.float32)
    import torch

    # World ray directions: exact in float64 (see _snapped_pose), so they are formed one
    # axis at a time from the camera's contiguous rows (the same values as a matrix
    # product, without its (N, 3) float64 temporary), rounded to float32 once, and kept
    # as contiguous rows for the shading below. (Up to the sign of an exactly zero
    # component, which no product, sum or comparison below can tell apart.)
    d_cam = torch.from_numpy(_camera_rays(K, width, height))
    N = d_cam.shape[1]
    D = torch.empty((3, N), dtype=torch.float32)
    acc = torch.empty(N, dtype=torch.float64)
    for j in range(3):
        torch.mul(d_cam[0], float(R[j, 0]), out=acc)
        acc.add_(d_cam[1], alpha=float(R[j, 1]))
        acc.add_(d_cam[2], alpha=float(R[j, 2]))
        D[j].copy_(acc)
    del acc
    # The caster's (N, 6) rays, origin beside direction, interleaved by OpenCV (several
    # times faster than a strided copy in torch or numpy).
    Dn = D.numpy()
    rays = cv2.merge([np.full(N, v, np.float32) for v in t] + [Dn[0], Dn[1], Dn[2]])
    hit = world.scene.cast_rays(o3d.core.Tensor.from_numpy(rays.reshape(N, 6)),
                                nthreads=NTHREADS)
    del rays
    t_hit = hit["t_hit"].numpy()
    t1 = time.perf_counter()
    exposure = world.exposure if exposure is None else exposure
    shade = _shade_compiled if shading_engine() == "numba" else _shade_torch
    out = shade(world, K, width, height, float(exposure), t, D, t_hit, hit)
    if timings is not None:
        timings["raycast"] = timings.get("raycast", 0.0) + (t1 - t0)
        timings["shading"] = timings.get("shading", 0.0) + (time.perf_counter() - t1)
    return out


#: The shading engine: "numba" (compiled passes, :mod:`.shade_kernel`, where numba
#: imports) or "torch" (element-wise torch kernels: the reference, and the fallback).
#: Both give the same bytes (tests/test_synth.py).
_ENGINE = "numba"
#: Tests set a dict here to receive the engines' gain before gamma ((N,) float32), which
#: both must compute bit for bit alike (tests/test_synth.py).
_PROBE: dict | None = None


def shading_engine() -> str:
    """The engine :func:`render_camera` shades with: "numba" (the compiled passes of
    :mod:`smallobs_lite.synth.shade_kernel`, where numba imports) or "torch".

    Explained in ``notebooks/01_tour_of_the_data.ipynb``.
    """
    from ..optional import has_numba

    return "numba" if _ENGINE == "numba" and has_numba() else "torch"


def _shade_torch(world, K, width, height, exposure, t, D, t_hit, hit) -> CameraImage:
    """The shading of :func:`render_camera` in torch element-wise kernels (every core).

    ``t`` is the float32 camera origin, ``D`` the (3, N) float32 world ray directions,
    ``hit`` the ray caster's result for them and ``t_hit`` its (N,) hit distances."""
    import cv2
    import torch

    found = np.isfinite(t_hit)
    gid = hit["geometry_ids"].numpy().astype(np.int64)
    gid[~found] = world.table["miss"]
    # The normals as one contiguous row per axis, as the directions: the shading's
    # element-wise kernels run several times faster on contiguous rows than on columns.
    n_t = torch.from_numpy(np.ascontiguousarray(hit["primitive_normals"].numpy().T))
    tab = world.table
    gid_t = torch.from_numpy(gid)
    th = torch.from_numpy(t_hit)
    found_t = torch.from_numpy(found)
    t_safe = torch.where(found_t, th, 0.0)
    dx, dy, dz = D[0], D[1], D[2]
    px, py, pz = t_safe * dx + float(t[0]), t_safe * dy + float(t[1]), t_safe * dz + float(t[2])
    # The per-geometry attributes gathered for every pixel, each from its own small row
    # (colour and texture as float32, the rest in their own types).
    rows = np.ascontiguousarray(np.column_stack([_colours(tab), tab["texture"]]).T,
                                np.float32)
    per_px = [torch.index_select(row, 0, gid_t) for row in torch.from_numpy(rows)]
    label_t = torch.index_select(torch.from_numpy(tab["label"]), 0, gid_t)
    ground = torch.index_select(torch.from_numpy(tab["tex_kind"] == TEX_GROUND), 0, gid_t)
    inst_t = torch.index_select(torch.from_numpy(tab["instance"].astype(np.int32)), 0, gid_t)
    obstacle = label_t >= 2
    flat = obstacle & ground
    # A camouflaged obstacle has the asphalt's texture, but not the patch of it that lies
    # behind it: shifting its lookup makes the outline a texture seam, as on a real stone.
    a = torch.where(ground, px + 17.3 * flat, px + py).reshape(height, width)
    b = torch.where(ground, py + 11.1 * flat, pz).reshape(height, width)
    fine, coarse = world.noise
    # The fine octave (4 cm cells) fades out where a pixel covers several cells, so that
    # distant asphalt does not sparkle from frame to frame.
    w_fine = torch.exp(-torch.square(t_safe * (1.0 / (K[0, 0] * 0.04))))
    tex = 0.6 * w_fine * torch.from_numpy(_sample_wrap(fine, a * 25, b * 25)).reshape(-1)
    tex += 0.4 * torch.from_numpy(_sample_wrap(coarse, a * 2.0, b * 2.0)).reshape(-1)
    # Lambert term with normals turned towards the camera.
    sun = torch.from_numpy(world.sun.astype(np.float32))
    # Its sign decides the lit side: one summation order, as _dot3.
    ndotd = n_t[0] * D[0] + n_t[1] * D[1] + n_t[2] * D[2]
    ndots = n_t[0] * sun[0] + n_t[1] * sun[1] + n_t[2] * sun[2]
    diffuse = torch.clamp(torch.where(ndotd > 0, -ndots, ndots), min=0)
    # Camouflaged obstacles (the asphalt's texture kind on an obstacle) are shaded like the
    # road around them: only their outline, cast shadow and the LiDAR give them away.
    diffuse = torch.where(flat, torch.clamp(sun[2], min=0).expand_as(diffuse), diffuse)
    if world.shadow is not None:
        diffuse = _shadowed(world, diffuse, found_t & ~obstacle, obstacle & found_t, px, py,
                            pz, sun, height, width)
    gain = (1.0 + per_px[3] * tex) * (world.ambient + world.direct * diffuse)
    # Sky (the table's "miss" row holds its colour): brighter towards the zenith.
    gain = torch.where(found_t, gain, 0.9 + 0.1 * torch.clamp(dz, 0, 1)) * exposure
    # sRGB(c * g) = sRGB(c) * g^(1/2.2): gamma is applied to the few geometry colours and
    # to the one gain per pixel instead of to three channels per pixel.
    gain = torch.clamp(gain, min=0)
    if _PROBE is not None:
        _PROBE["gain"] = gain.numpy().copy()
    g = torch.pow(gain, 1 / 2.2)
    planes = [torch.clamp(per_px[c] * g, 0, 255).to(torch.uint8).numpy() for c in range(3)]
    img = cv2.merge(planes).reshape(height, width, 3)  # interleaved: faster than a copy
    label = label_t.numpy().reshape(height, width)
    inst = inst_t.numpy().astype(np.uint16).reshape(height, width)
    img = cv2.GaussianBlur(img, (3, 3), 0.6)  # lens softness; also anti-aliases edges
    depth = torch.where(found_t, th, float("inf")).numpy().reshape(height, width)
    return CameraImage(image=img, label=label, instance=inst, depth=depth)


def _shade_compiled(world, K, width, height, exposure, t, D, t_hit, hit) -> CameraImage:
    """:func:`_shade_torch`'s shading in three compiled passes over the pixels
    (:mod:`.shade_kernel`), each split between the cores; the exponential, the power and
    the lookups between them are the same torch and OpenCV calls on the same arrays."""
    from concurrent.futures import ThreadPoolExecutor

    import cv2
    import torch

    from .shade_kernel import kernels

    surface, gain_pass, colour_pass = kernels()
    N = height * width
    tab = world.table
    rgb_of = np.ascontiguousarray(_colours(tab).T, np.float32)
    shadows = world.shadow is not None
    fine, coarse = world.noise
    f32 = np.float32
    sun = world.sun.astype(np.float32)
    so = world.shadow_origin
    c = np.array([t[0], t[1], t[2], 17.3, 11.1, 1.0 / (K[0, 0] * 0.04), 25, 2.0,
                  f32(1.0) / f32(fine.shape[0]), fine.shape[0],
                  f32(1.0) / f32(coarse.shape[0]), coarse.shape[0],
                  sun[0], sun[1], sun[2], max(sun[2], f32(0.0)),
                  world.curb_height + 0.03, so[0], so[1], 1.0 / world.shadow_cell], f32)
    # The arrays torch's exp and pow read are float32 torch tensors, aligned as in the
    # torch engine: a precaution (an unaligned exp gave the same values when tried).
    negsq_t, gain_t = torch.empty(N, dtype=torch.float32), torch.empty(N, dtype=torch.float32)
    gid = np.empty(N, np.int64)
    flags = np.empty(N, np.uint8)
    obstacle_hit = np.empty(N, np.bool_)
    fu, fv, cu, cv, diffuse, texamp = (np.empty(N, f32) for _ in range(6))
    su, sv = (np.empty(N if shadows else 1, f32) for _ in range(2))
    label = np.empty(N, np.uint8)
    inst = np.empty(N, np.uint16)
    depth = np.empty(N, f32)
    Dn = D.numpy()
    normals = hit["primitive_normals"].numpy()
    gid_raw = hit["geometry_ids"].numpy()
    cuts = np.linspace(0, N, NTHREADS + 1).astype(np.int64)
    spans = list(zip(cuts[:-1].tolist(), cuts[1:].tolist(), strict=True))

    with ThreadPoolExecutor(max_workers=NTHREADS) as pool:
        def each(fn, *args):
            for f in [pool.submit(fn, s, e, *args) for s, e in spans]:
                f.result()

        each(surface, t_hit, Dn, normals, gid_raw, int(tab["miss"]), tab["label"],
             tab["tex_kind"] == TEX_GROUND, tab["instance"].astype(np.int32),
             tab["texture"].astype(f32), c, shadows, gid, flags, obstacle_hit,
             negsq_t.numpy(), fu, fv, cu, cv, su, sv, diffuse, texamp, label, inst, depth)
        w_fine = torch.exp(negsq_t).numpy()
        hw = (height, width)
        fine_v = cv2.remap(fine, fu.reshape(hw), fv.reshape(hw), cv2.INTER_LINEAR,
                           borderMode=cv2.BORDER_WRAP).reshape(-1)
        coarse_v = cv2.remap(coarse, cu.reshape(hw), cv.reshape(hw), cv2.INTER_LINEAR,
                             borderMode=cv2.BORDER_WRAP).reshape(-1)
        lit = _sample_grid(world.shadow, su.reshape(hw), sv.reshape(hw)).reshape(-1) \
            if shadows else su
        if shadows:
            # One shadow ray per obstacle pixel, as _shadowed casts them.
            sel = np.flatnonzero(obstacle_hit)
            if len(sel):
                ts = t_hit[sel]
                origin = np.stack([ts * Dn[k, sel] + t[k] for k in range(3)], 1) + sun
                srays = np.concatenate([origin, np.broadcast_to(sun, origin.shape)], 1)
                occ = world.scene.test_occlusions(_o3d_tensor(srays), nthreads=NTHREADS)
                diffuse[sel] = diffuse[sel] * (~occ.numpy()).astype(f32)
        k = np.array([0.6, 0.4, world.ambient, world.direct, 0.9, 0.1, exposure], f32)
        each(gain_pass, flags, w_fine, fine_v, coarse_v, lit, diffuse, texamp, Dn[2], k,
             gain_t.numpy())
        if _PROBE is not None:
            _PROBE["gain"] = gain_t.numpy().copy()
        g = torch.pow(gain_t, 1 / 2.2).numpy()
        img = np.empty((N, 3), np.uint8)
        each(colour_pass, gid, rgb_of, g, img)
    img = cv2.GaussianBlur(img.reshape(height, width, 3), (3, 3), 0.6)
    return CameraImage(image=img, label=label.reshape(hw), instance=inst.reshape(hw),
                       depth=depth.reshape(hw))


def _o3d_tensor(a: np.ndarray):
    """An Open3D tensor of a contiguous float32 copy of ``a``."""
    return _o3d().core.Tensor.from_numpy(np.ascontiguousarray(a, dtype=np.float32))


def _colours(tab: dict) -> np.ndarray:
    """(G, 3) float32 sRGB colours [0, 255] of the scene table's geometries; the "miss"
    row is the sky's."""
    colour = _srgb255(tab["rgb"])
    colour[tab["miss"]] = _srgb255(np.array([0.55, 0.70, 0.92], np.float32))
    return colour


def _srgb255(rgb: np.ndarray) -> np.ndarray:
    """255 * rgb^(1/2.2), float32, through the C library's pow (numpy's own kernel for
    the power differs between AVX-512 and other CPUs in the last bit)."""
    import math

    flat = [255.0 * math.pow(float(c), 1 / 2.2) for c in np.asarray(rgb).ravel()]
    return np.array(flat, dtype=np.float32).reshape(np.shape(rgb))


def _sample_grid(grid: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Bilinear lookup of a (non-periodic) grid at (H, W) maps; outside counts as 1 (lit)."""
    import cv2

    return cv2.remap(grid, u.astype(np.float32, copy=False), v.astype(np.float32, copy=False),
                     cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=1.0)


def full_sweep(seed: int = 0) -> np.ndarray:
    """A complete VLP-16 sweep (16 x 1800 = 28,800 returns, none dropped) inside a
    30 m cylindrical room with a flat floor 1.75 m below the sensor and 20 small boxes
    on the floor: the worst case for the breakpoint benchmark (chapter 02 section 7).

    Explained in ``notebooks/02_breakpoint_geometry.ipynb``.
    """
    rng = np.random.default_rng(seed)
    dirs, laser, _ = vlp16_directions()
    h, R = 1.75, 30.0
    horiz = np.hypot(dirs[:, 0], dirs[:, 1])
    t_wall = R / horiz
    t_floor = np.where(dirs[:, 2] < 0, h / np.maximum(-dirs[:, 2], 1e-9), np.inf)
    t = np.minimum(t_wall, t_floor)
    az = np.arctan2(dirs[:, 1], dirs[:, 0])
    for _ in range(20):  # boxes: 20-40 cm wide, 25 cm tall, 5-25 m away
        a0, dist, half = rng.uniform(-np.pi, np.pi), rng.uniform(5, 25), rng.uniform(0.1, 0.2)
        near = (np.abs(np.angle(np.exp(1j * (az - a0)))) < half / dist)
        z_at = dirs[:, 2] * dist / np.maximum(horiz, 1e-9)
        hit = near & (t * horiz > dist) & (z_at <= -h + 0.25) & (z_at >= -h)
        t = np.where(hit, dist / horiz, t)
    t = t + rng.normal(0, 0.012, t.shape)
    pts = np.zeros((len(t), 5), np.float32)
    pts[:, :3] = dirs * t[:, None]
    pts[:, 3] = 20
    pts[:, 4] = VLP16_LASER_TO_RING[laser]
    return pts
