"""The synthetic scene: a road with or without curbs, its surroundings and small obstacles.

Every surface is a triangle mesh in one Open3D ``RaycastingScene`` that both sensors
see. Each mesh has a row in :class:`SceneTable` (class label, instance id, colour,
texture, LiDAR reflectivity), indexed by the ``geometry_ids`` the ray caster returns,
so labels of pixels and LiDAR points come for free.

World frame: z up, the road surface at z = 0 (the route starts at the origin, heading +x).
Label values: 0 off-road, 1 road, 2..9 small-obstacle kinds (:data:`OBSTACLE_KINDS`).

Explained in ``notebooks/01_tour_of_the_data.ipynb``.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field

import numpy as np

from ..optional import import_open3d

__all__ = [
    "OBSTACLE_KINDS",
    "ROAD_RGB",
    "Route",
    "Obstacle",
    "SceneTable",
    "World",
    "SceneParams",
    "build_world",
    "snap",
    "POSITION_STEP_M",
    "DIRECTION_STEP",
]

#: The eight obstacle kinds: label value = 2 + index. Sizes are (length, width, height)
#: ranges [m]; the longest side stays within 10-50 cm as in the Small Obstacle Dataset.
OBSTACLE_KINDS = (
    {"name": "stone", "size": ((0.12, 0.35), (0.10, 0.30), (0.08, 0.22))},
    {"name": "brick", "size": ((0.22, 0.24), (0.10, 0.12), (0.07, 0.09))},
    {"name": "plastic", "size": ((0.20, 0.45), (0.15, 0.35), (0.08, 0.18))},
    {"name": "cardboard", "size": ((0.25, 0.50), (0.20, 0.40), (0.15, 0.35))},
    {"name": "wood", "size": ((0.30, 0.50), (0.06, 0.14), (0.05, 0.12))},
    {"name": "animal", "size": ((0.35, 0.50), (0.18, 0.28), (0.15, 0.25))},
    {"name": "tyre", "size": ((0.35, 0.50), (0.35, 0.50), (0.12, 0.20))},
    {"name": "cone", "size": ((0.20, 0.35), (0.20, 0.35), (0.25, 0.45))},
)
_KIND_RGB = {
    "stone": (0.42, 0.40, 0.38), "brick": (0.55, 0.25, 0.18), "plastic": (0.20, 0.25, 0.55),
    "cardboard": (0.58, 0.45, 0.30), "wood": (0.45, 0.33, 0.20), "animal": (0.50, 0.42, 0.33),
    "tyre": (0.10, 0.10, 0.10), "cone": (0.85, 0.35, 0.10),
}
#: Asphalt albedo (linear RGB). Obstacles "close to the road's colour" are drawn near it.
ROAD_RGB = np.array([0.30, 0.30, 0.31])

#: Threads for Open3D's ray caster. Its default (0) sizes the pool from the host's
#: hardware threads, not this process's CPU affinity: on a 2-core slice of a big host it
#: runs twice as slow and its idle workers starve the numpy code that follows.
NTHREADS = max(1, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity")
               else (os.cpu_count() or 1))

#: Grids onto which every coordinate the ray caster receives is rounded (:func:`snap`):
#: positions [m] (mesh vertices, ray origins) and unit directions (rays, the sun). Both
#: are powers of two, so a snapped value is exact in float32 and products of snapped
#: values are exact in float64.
POSITION_STEP_M = 2.0 ** -14  # 61 um
DIRECTION_STEP = 2.0 ** -21  # 4.8e-7: 0.05 mm at 100 m

# Texture kinds: how the world-anchored noise is looked up at a hit point.
TEX_GROUND, TEX_VERTICAL = 0, 1


def snap(x, step: float) -> np.ndarray:
    """``x`` rounded to the nearest multiple of ``step`` (a power of two), float64.

    The scene's geometry comes from sines, cosines and small matrix products, whose last
    bit depends on the CPU (numpy's AVX-512 kernels and OpenBLAS's per-CPU kernels round
    otherwise than their AVX2 ones). Rounding to a grid 10^8 times coarser than those
    differences before the ray caster decides what a ray hits gives it the same input on
    any CPU, so labels, instances and LiDAR returns come out identical. A value changes
    only if it lies within one float64 rounding of a grid midpoint: a chance of about
    1e-9 per coordinate.

    Explained in ``notebooks/00_setup_check.ipynb``.
    """
    return np.round(np.asarray(x, dtype=np.float64) / step) * step


@dataclass
class Route:
    """The road centreline, sampled every ``ds`` metres.

    Attributes
    ----------
    xy : (M, 2) centreline points [m]; heading : (M,) [rad]; s : (M,) arc length [m].
    width : road width [m].
    """

    xy: np.ndarray
    heading: np.ndarray
    s: np.ndarray
    width: float

    def at(self, s: np.ndarray, lateral: np.ndarray | float = 0.0):
        """World (x, y) and heading at arc length ``s`` and lateral offset (left +) [m]."""
        s = np.asarray(s, dtype=np.float64)
        x = np.interp(s, self.s, self.xy[:, 0])
        y = np.interp(s, self.s, self.xy[:, 1])
        h = np.interp(s, self.s, np.unwrap(self.heading))
        lat = np.asarray(lateral, dtype=np.float64)
        return np.stack([x - lat * np.sin(h), y + lat * np.cos(h)], axis=-1), h


@dataclass
class Obstacle:
    """One small obstacle instance (ground truth, saved in ``obstacles.json``)."""

    instance: int
    kind: int  # index into OBSTACLE_KINDS; label value is 2 + kind
    position: np.ndarray  # world (x, y, z) of the footprint centre [m]
    size: np.ndarray  # (length, width, height) [m]
    yaw: float  # [rad]
    rgb: tuple[float, float, float]
    road_coloured: bool
    s: float  # arc length along the route [m]
    lateral: float  # left of the centreline [m]
    camouflaged: bool = False  # the asphalt's albedo and texture

    def to_dict(self) -> dict:
        return {
            "instance": self.instance, "kind": OBSTACLE_KINDS[self.kind]["name"],
            "label": 2 + self.kind, "position": np.round(self.position, 4).tolist(),
            "size": np.round(self.size, 4).tolist(), "yaw": round(float(self.yaw), 4),
            "road_coloured": self.road_coloured, "camouflaged": self.camouflaged,
            "s": round(self.s, 3),
            "lateral": round(self.lateral, 3),
        }


@dataclass
class SceneTable:
    """Per-geometry attributes, indexed by the ray caster's geometry id."""

    label: list[int] = field(default_factory=list)
    instance: list[int] = field(default_factory=list)
    rgb: list[tuple[float, float, float]] = field(default_factory=list)
    texture: list[float] = field(default_factory=list)  # noise amplitude (0 = flat colour)
    tex_kind: list[int] = field(default_factory=list)
    reflectivity: list[float] = field(default_factory=list)  # LiDAR, 0..1 diffuse, >1 retro

    def arrays(self) -> dict[str, np.ndarray]:
        # One extra row (index = len) stands for "no hit": sky, label 0, no return.
        n = len(self.label)
        out = {
            "label": np.array(self.label + [0], dtype=np.uint8),
            "instance": np.array(self.instance + [0], dtype=np.uint16),
            "rgb": np.array(self.rgb + [(0.0, 0.0, 0.0)], dtype=np.float32),
            "texture": np.array(self.texture + [0.0], dtype=np.float32),
            "tex_kind": np.array(self.tex_kind + [0], dtype=np.uint8),
            "reflectivity": np.array(self.reflectivity + [0.0], dtype=np.float32),
        }
        out["miss"] = np.int64(n)
        return out


@dataclass
class World:
    """A built scene: the ray caster, its attribute table, the route and the obstacles."""

    scene: object  # open3d.t.geometry.RaycastingScene
    table: dict[str, np.ndarray]
    route: Route
    obstacles: list[Obstacle]
    curbs: bool
    curb_height: float
    sun: np.ndarray  # unit vector towards the sun (world)
    noise: tuple[np.ndarray, np.ndarray]  # fine and coarse texture tiles
    num_geometries: int
    ambient: float = 0.35  # light on every surface (sky), share of the albedo
    direct: float = 0.75  # sunlight on a surface facing the sun, share of the albedo
    exposure: float = 1.0  # the camera's brightness factor
    shadow: np.ndarray | None = None  # (H, W) float32 1 lit / 0 shadow on the ground grid
    shadow_origin: tuple[float, float] = (0.0, 0.0)  # world (x, y) of cell (0, 0) [m]
    shadow_cell: float = 0.1  # [m]
    #: (T, 3, 3) float64 corners of every triangle (snapped, as the ray caster has them),
    #: the triangles of geometry g from row ``first_triangle[g]``.
    corners: np.ndarray | None = None
    first_triangle: np.ndarray | None = None  # (G + 1,) int64

    def exact_hits(self, origin: np.ndarray, dirs: np.ndarray, gid: np.ndarray,
                   pid: np.ndarray, found: np.ndarray, t_caster: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray]:
        """Distance and unit normal of each hit, recomputed in float64 from its triangle.

        The ray caster (Embree) computes the hit distance in float32, and its kernels for
        other instruction sets (AVX without FMA, AVX2) round it otherwise: the LiDAR's
        2 mm range quantisation then flips for a few returns per scan. Which triangle a
        ray hits is decided by the caster; where it lies along the ray is computed here
        with the snapped corners, in one fixed order, the same on every CPU.

        Parameters
        ----------
        origin : (3,) ray origin, on the position grid [m]. dirs : (N, 3) float64 ray
        directions (not normalised: the distance is in units of their length).
        gid, pid : (N,) geometry and primitive ids from the caster. found : (N,) bool.
        t_caster : (N,) the caster's distances (kept where the plane gives none).

        Returns
        -------
        t : (N,) float64, inf where nothing was hit; normal : (N, 3) float64 unit normals
        (either orientation), zero where nothing was hit.
        """
        t = np.full(len(found), np.inf)
        normal = np.zeros((len(found), 3))
        idx = self.first_triangle[gid[found]] + pid[found]
        c = self.corners[idx]
        e1, e2 = c[:, 1] - c[:, 0], c[:, 2] - c[:, 0]  # exact: corners on a 2^-14 grid
        n = np.stack([e1[:, 1] * e2[:, 2] - e1[:, 2] * e2[:, 1],
                      e1[:, 2] * e2[:, 0] - e1[:, 0] * e2[:, 2],
                      e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]], axis=1)
        d = dirs[found]
        w = c[:, 0] - origin
        tp = (n[:, 0] * w[:, 0] + n[:, 1] * w[:, 1] + n[:, 2] * w[:, 2]) / (
            n[:, 0] * d[:, 0] + n[:, 1] * d[:, 1] + n[:, 2] * d[:, 2])
        good = np.isfinite(tp) & (tp > 0)
        t[found] = np.where(good, tp, t_caster[found])
        length = np.sqrt(n[:, 0] * n[:, 0] + n[:, 1] * n[:, 1] + n[:, 2] * n[:, 2])
        normal[found] = n / np.where(length > 0, length, 1.0)[:, None]
        return t, normal


def _shadow_map(scene, o3d, route: Route, sun: np.ndarray, margin: float = 25.0,
                cell: float = 0.1):
    """Sun visibility on a ground grid around the route (the scene is static, so the
    shadows on the ground are computed once per sequence, not per pixel per frame)."""
    lo = snap(route.xy.min(0) - margin, POSITION_STEP_M)
    hi = snap(route.xy.max(0) + margin, POSITION_STEP_M)
    nx, ny = (np.ceil((hi - lo) / cell)).astype(int)
    gx, gy = np.meshgrid(lo[0] + cell * np.arange(nx), lo[1] + cell * np.arange(ny))
    rays = np.empty((gx.size, 6), dtype=np.float32)
    rays[:, 0], rays[:, 1], rays[:, 2] = gx.ravel(), gy.ravel(), 0.01
    rays[:, 3:] = sun  # snapped by _Scene.sun
    occ = scene.test_occlusions(o3d.core.Tensor.from_numpy(rays), nthreads=NTHREADS).numpy()
    return (~occ).astype(np.float32).reshape(ny, nx), (float(lo[0]), float(lo[1])), cell


# ------------------------------------------------------------------------- meshes


def _strip(route: Route, l0: float, l1: float, z0: float, z1: float | None = None,
           s_range=None):
    """Triangles of a band along the route between lateral offsets l0 < l1.

    With ``z1`` given, the band is vertical at lateral ``l0`` from height z0 to z1 (a curb
    face); otherwise it is horizontal at height z0.
    """
    s = route.s if s_range is None else route.s[(route.s >= s_range[0]) & (route.s <= s_range[1])]
    if z1 is None:
        a, _ = route.at(s, l0)
        b, _ = route.at(s, l1)
        va = np.column_stack([a, np.full(len(s), z0)])
        vb = np.column_stack([b, np.full(len(s), z0)])
    else:
        a, _ = route.at(s, l0)
        va = np.column_stack([a, np.full(len(s), z0)])
        vb = np.column_stack([a, np.full(len(s), z1)])
    verts = np.vstack([va, vb])
    n = len(s)
    i = np.arange(n - 1)
    tris = np.vstack([np.column_stack([i, i + 1, n + i]),
                      np.column_stack([i + 1, n + i + 1, n + i])])
    return verts, tris


def _box(size, center, yaw=0.0):
    L, W, H = size
    corners = np.array([[sx * L / 2, sy * W / 2, sz * H] for sz in (0, 1) for sy in (-1, 1)
                        for sx in (-1, 1)])
    tris = np.array([[0, 2, 1], [1, 2, 3], [4, 5, 6], [5, 7, 6], [0, 1, 4], [1, 5, 4],
                     [2, 6, 3], [3, 6, 7], [0, 4, 2], [2, 4, 6], [1, 3, 5], [3, 7, 5]])
    return _place(corners, tris, center, yaw)


def _place(verts, tris, center, yaw):
    c, s = np.cos(yaw), np.sin(yaw)
    R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    return verts @ R.T + np.asarray(center, dtype=np.float64), np.asarray(tris)


def _legacy_to_arrays(mesh):
    return np.asarray(mesh.vertices).copy(), np.asarray(mesh.triangles).copy()


def _obstacle_mesh(o3d, kind: str, size, rng: np.random.Generator):
    """Vertices (base at z = 0, centred) and triangles of one obstacle of ``size``."""
    L, W, H = size
    if kind in ("brick", "cardboard"):
        return _box(size, (0, 0, 0))
    if kind == "stone":
        m = o3d.geometry.TriangleMesh.create_sphere(0.5, resolution=6)
        v, t = _legacy_to_arrays(m)
        v *= 1.0 + rng.uniform(-0.18, 0.18, (len(v), 1))
    elif kind == "plastic":
        m = o3d.geometry.TriangleMesh.create_sphere(0.5, resolution=6)
        v, t = _legacy_to_arrays(m)
        v *= 1.0 + rng.uniform(-0.25, 0.1, (len(v), 1))
    elif kind == "animal":
        body = o3d.geometry.TriangleMesh.create_sphere(0.5, resolution=8)
        v, t = _legacy_to_arrays(body)
    elif kind == "wood":
        m = o3d.geometry.TriangleMesh.create_cylinder(0.5, 1.0, resolution=10)
        v, t = _legacy_to_arrays(m)
        v = v[:, [2, 0, 1]]  # lie the log along x
    elif kind == "tyre":
        m = o3d.geometry.TriangleMesh.create_torus(0.36, 0.14, radial_resolution=16,
                                                   tubular_resolution=8)
        v, t = _legacy_to_arrays(m)
    elif kind == "cone":
        m = o3d.geometry.TriangleMesh.create_cone(0.5, 1.0, resolution=12)
        v, t = _legacy_to_arrays(m)
    else:  # pragma: no cover - kinds are a closed list
        raise ValueError(f"unknown obstacle kind {kind!r}")
    lo, hi = v.min(0), v.max(0)
    v = (v - (lo + hi) / 2) / np.maximum(hi - lo, 1e-9) * np.array([L, W, H])
    v[:, 2] += H / 2
    return v, t


# ------------------------------------------------------------------------- building


def make_route(rng: np.random.Generator, length: float, width: float, curvy: bool,
               ds: float = 0.5) -> Route:
    """A centreline of straight pieces and constant-curvature bends (radius 35-120 m)."""
    n = int(np.ceil(length / ds)) + 1
    s = np.arange(n) * ds
    kappa = np.zeros(n)
    if curvy:
        pos = rng.uniform(15, 40)
        while pos < length:
            seg = rng.uniform(20, 45)
            radius = rng.uniform(35, 120) * rng.choice([-1, 1])
            kappa[(s >= pos) & (s < pos + seg)] = 1.0 / radius
            pos += seg + rng.uniform(15, 40)
    heading = np.concatenate([[0.0], np.cumsum(kappa[:-1] * ds)])
    xy = np.column_stack([np.cumsum(np.cos(heading)) * ds, np.cumsum(np.sin(heading)) * ds])
    xy -= xy[0]
    return Route(xy=xy, heading=heading, s=s, width=width)


class _Builder:
    def __init__(self, o3d):
        self.o3d = o3d
        self.scene = o3d.t.geometry.RaycastingScene()
        self.table = SceneTable()
        self.corners: list[np.ndarray] = []  # per geometry: (T, 3, 3) snapped vertices

    def add(self, verts, tris, label, rgb, texture=0.06, tex_kind=TEX_VERTICAL,
            reflectivity=0.2, instance=0):
        o3d = self.o3d
        verts = snap(verts, POSITION_STEP_M)
        tris = np.asarray(tris, dtype=np.int32)
        mesh = o3d.t.geometry.TriangleMesh()
        mesh.vertex.positions = o3d.core.Tensor(verts.astype(np.float32))
        mesh.triangle.indices = o3d.core.Tensor(tris)
        gid = self.scene.add_triangles(mesh)
        assert gid == len(self.table.label)
        self.corners.append(verts[tris])
        t = self.table
        t.label.append(label)
        t.instance.append(instance)
        t.rgb.append(tuple(float(c) for c in rgb))
        t.texture.append(texture)
        t.tex_kind.append(tex_kind)
        t.reflectivity.append(reflectivity)
        return gid


def _noise_tile(rng: np.random.Generator, size: int, smooth: int) -> np.ndarray:
    """A periodic, smooth value-noise tile in [-1, 1] (float32, size x size)."""
    import cv2

    base = rng.uniform(-1, 1, (size // smooth, size // smooth)).astype(np.float32)
    big = np.tile(base, (3, 3))
    up = cv2.resize(big, (3 * size, 3 * size), interpolation=cv2.INTER_CUBIC)
    tile = up[size:2 * size, size:2 * size]
    return (tile / max(np.abs(tile).max(), 1e-6)).astype(np.float32)


@dataclass(frozen=True)
class SceneParams:
    """The distributions a scene is drawn from (uniform ranges ``(lo, hi)``; lengths [m]).

    The synthetic world's choices, stated in one place; chapter 01 shows their effect.
    """

    road_width: tuple = (6.5, 8.0)
    curb_height: tuple = (0.10, 0.15)
    sidewalk_width: tuple = (2.0, 3.5)
    road_albedo_scale: tuple = (0.85, 1.15)  # of ROAD_RGB, per scene
    decal_every: float = 6.0  # one flat road decal per this many metres ahead of the ego
    decal_kinds: tuple = (("stain", 0.4), ("patch", 0.3), ("lookalike", 0.3))
    centre_dash_period: float = 9.0  # dashed centre line: 3 m dashes
    obstacle_first: tuple = (6.0, 14.0)  # ahead of the ego's start
    obstacle_spacing: tuple = (4.0, 11.0)  # between consecutive obstacles
    obstacle_ahead: float = 60.0  # obstacles stop this far beyond the ego's last position
    obstacle_in_lane: float = 0.5  # share placed in the ego lane (+-1.2 m)
    #: Share of obstacles made like the asphalt: its albedo (x 0.92-1.08) and texture, so
    #: that only shape, shading and the LiDAR give them away (a hard real data set's
    #: road-coloured stones, bags and debris).
    camouflaged_fraction: float = 0.35
    road_coloured_fraction: float = 0.25  # share of the others coloured near the asphalt
    sun_elevation_deg: tuple = (30.0, 60.0)
    #: Per sequence, how overcast the sky is (0 clear, 1 overcast): the ambient share of
    #: the light goes from 0.35 to 0.75 and the direct sunlight from 0.75 to 0.30, so
    #: shadows and shading are strong on clear days and faint on grey ones.
    overcast: tuple = (0.0, 1.0)
    exposure: tuple = (0.8, 1.2)  # per sequence, the camera's brightness factor


class _Scene:
    """The pieces of one scene being built; each ``add_*`` draws from ``rng`` in a fixed
    order, so that a seed gives the same scene."""

    def __init__(self, rng: np.random.Generator, o3d, p: SceneParams, length: float,
                 curbs: bool, curvy: bool):
        self.rng, self.o3d, self.p, self.length, self.curbs = rng, o3d, p, length, curbs
        self.b = _Builder(o3d)
        self.width = float(rng.uniform(*p.road_width))
        self.route = make_route(rng, length, self.width, curvy)
        self.half = self.width / 2
        self.curb_h = float(rng.uniform(*p.curb_height)) if curbs else 0.0
        self.road_rgb = ROAD_RGB * rng.uniform(*p.road_albedo_scale)
        self.side_w = 0.0

    def add_road(self) -> None:
        """Road surface (label 1) and, with curbs, curb faces + sidewalks (label 0), then
        the off-road ground."""
        rng, b, route, half = self.rng, self.b, self.route, self.half
        v, t = _strip(route, -half, half, 0.0)
        b.add(v, t, 1, self.road_rgb, texture=0.22, tex_kind=TEX_GROUND, reflectivity=0.10)
        self.side_w = side_w = float(rng.uniform(*self.p.sidewalk_width))
        if self.curbs:
            for sgn in (-1, 1):
                v, t = _strip(route, sgn * half, 0, 0.0, self.curb_h)
                b.add(v, t, 0, (0.55, 0.55, 0.52), texture=0.05, reflectivity=0.30)
                lo, hi = sorted([sgn * half, sgn * (half + side_w)])
                v, t = _strip(route, lo, hi, self.curb_h)
                b.add(v, t, 0, (0.50, 0.48, 0.45), texture=0.12, tex_kind=TEX_GROUND,
                      reflectivity=0.25)
                v, t = _strip(route, sgn * (half + side_w), 0, 0.0, self.curb_h)
                b.add(v, t, 0, (0.50, 0.48, 0.45), texture=0.05, reflectivity=0.25)
        # Off-road ground: one large quad just below the road so the road wins every ray.
        c = route.xy.mean(0)
        ext = self.length + 200
        gv = np.array([[c[0] - ext, c[1] - ext, -0.004], [c[0] + ext, c[1] - ext, -0.004],
                       [c[0] + ext, c[1] + ext, -0.004], [c[0] - ext, c[1] + ext, -0.004]])
        ground_rgb = (0.33, 0.36, 0.22) if rng.random() < 0.5 else (0.40, 0.34, 0.26)
        b.add(gv, [[0, 1, 2], [0, 2, 3]], 0, ground_rgb, texture=0.25, tex_kind=TEX_GROUND,
              reflectivity=0.35)

    def _decal(self, s0, lat, size, yaw, rgb, refl, z=0.004, poly=None) -> None:
        """A flat road decal (label 1) of ``size`` (length, width) [m], 3-6 mm above the
        asphalt: below the LiDAR's noise, visible to the camera."""
        (xy,), (h,) = self.route.at([s0], lat)
        L, W = size
        if poly is None:
            verts, tris = _box((L, W, 0.0), (xy[0], xy[1], z), h + yaw)
            verts, tris = verts[:4], np.array([[0, 2, 1], [1, 2, 3]])
        else:
            ang = np.linspace(0, 2 * np.pi, poly, endpoint=False)
            rad = 1.0 + self.rng.uniform(-0.35, 0.25, poly)
            ring = np.column_stack([np.cos(ang) * rad * L / 2, np.sin(ang) * rad * W / 2,
                                    np.zeros(poly)])
            verts = np.vstack([[0, 0, 0], ring])
            tris = np.array([[0, 1 + k, 1 + (k + 1) % poly] for k in range(poly)])
            verts, tris = _place(verts, tris, (xy[0], xy[1], z), h + yaw)
        self.b.add(verts, tris, 1, rgb, texture=0.06, tex_kind=TEX_GROUND, reflectivity=refl)

    def add_decals(self, ego_s_range) -> None:
        """Lane markings, stains, patches and flat look-alikes of obstacles (no height)."""
        rng, p, half, road_rgb = self.rng, self.p, self.half, self.road_rgb
        for s0 in np.arange(rng.uniform(0, p.centre_dash_period), self.length - 3,
                            p.centre_dash_period):  # dashed centre line
            self._decal(s0 + 1.5, 0.0, (3.0, 0.15), 0.0, (0.80, 0.80, 0.78), 0.60)
        s_lo = ego_s_range[0]
        s_hi = min(ego_s_range[1] + p.obstacle_ahead + 5.0, self.length - 2)
        kinds, shares = zip(*p.decal_kinds, strict=True)
        for _ in range(int((s_hi - s_lo) / p.decal_every)):
            s0 = rng.uniform(s_lo, s_hi)
            lat = rng.uniform(-half + 0.4, half - 0.4)
            kind = rng.choice(list(kinds), p=list(shares))
            if kind == "stain":
                d = rng.uniform(0.3, 1.5)
                self._decal(s0, lat, (d, d * rng.uniform(0.5, 1.0)), rng.uniform(0, np.pi),
                            road_rgb * rng.uniform(0.35, 0.65), 0.06, z=0.003, poly=9)
            elif kind == "patch":
                self._decal(s0, lat, (rng.uniform(0.8, 3.0), rng.uniform(0.5, 2.0)),
                            rng.uniform(-0.2, 0.2), road_rgb * rng.uniform(0.7, 1.35), 0.12,
                            z=0.005)
            else:  # flat look-alike of an obstacle: same colours and size, no height
                k = OBSTACLE_KINDS[int(rng.integers(len(OBSTACLE_KINDS)))]
                size = (rng.uniform(*k["size"][0]), rng.uniform(*k["size"][1]))
                self._decal(s0, lat, size, rng.uniform(0, np.pi),
                            np.array(_KIND_RGB[k["name"]]) * rng.uniform(0.8, 1.1), 0.2,
                            z=0.006, poly=int(rng.integers(5, 10)))

    def add_obstacles(self, ego_s_range, ego_lateral: float) -> list[Obstacle]:
        """Small obstacles on the road (labels 2..9), each its own instance id."""
        rng, p, half, road_rgb = self.rng, self.p, self.half, self.road_rgb
        obstacles: list[Obstacle] = []
        s0 = ego_s_range[0] + rng.uniform(*p.obstacle_first)
        inst = 0
        while s0 < min(ego_s_range[1] + p.obstacle_ahead, self.length - 5):
            kind = int(rng.integers(len(OBSTACLE_KINDS)))
            spec = OBSTACLE_KINDS[kind]
            size = np.array([rng.uniform(*r) for r in spec["size"]])
            if rng.random() < p.obstacle_in_lane:
                lat = ego_lateral + rng.uniform(-1.2, 1.2)
            else:
                lat = rng.uniform(-half + 0.5, half - 0.5)
            lat = float(np.clip(lat, -half + 0.4, half - 0.4))
            (xy,), (h,) = self.route.at([s0], lat)
            yaw = float(h + rng.uniform(-np.pi, np.pi))
            look = rng.random()
            camouflaged = bool(look < p.camouflaged_fraction)
            road_col = camouflaged or bool(
                look < p.camouflaged_fraction + (1 - p.camouflaged_fraction)
                * p.road_coloured_fraction)
            if camouflaged:
                rgb, texture, tex_kind = road_rgb * rng.uniform(0.92, 1.08), 0.22, TEX_GROUND
            elif road_col:
                rgb, texture, tex_kind = road_rgb * rng.uniform(0.8, 1.25), 0.12, TEX_VERTICAL
            else:
                rgb, texture, tex_kind = (np.array(_KIND_RGB[spec["name"]])
                                          * rng.uniform(0.8, 1.15), 0.12, TEX_VERTICAL)
            inst += 1
            v, t = _obstacle_mesh(self.o3d, spec["name"], size, rng)
            v, t = _place(v, t, (xy[0], xy[1], 0.0), yaw)
            self.b.add(v, t, 2 + kind, rgb, texture=texture, tex_kind=tex_kind,
                       reflectivity=float(rng.uniform(0.15, 0.5)), instance=inst)
            obstacles.append(Obstacle(inst, kind, np.array([xy[0], xy[1], 0.0]), size, yaw,
                                      tuple(float(c) for c in rgb), road_col, float(s0), lat,
                                      camouflaged))
            s0 += rng.uniform(*p.obstacle_spacing)
        return obstacles

    def add_surroundings(self, obstacles: list[Obstacle]) -> None:
        """Off-road scenery (label 0): buildings, poles, parked cars, pedestrians."""
        rng, b, route, half, length = self.rng, self.b, self.route, self.half, self.length
        edge = half + (self.side_w if self.curbs else 0.0)
        base_z = self.curb_h if self.curbs else 0.0
        for sgn in (-1, 1):
            s_b = rng.uniform(0, 15)
            while s_b < length:
                L = rng.uniform(8, 25)
                if rng.random() < 0.75:
                    lat = sgn * (edge + rng.uniform(2.0, 10.0) + 4.0)
                    (xy,), (h,) = route.at([s_b + L / 2], lat)
                    col = rng.uniform(0.35, 0.8) * np.array([1.0, rng.uniform(0.85, 1.0),
                                                             rng.uniform(0.7, 1.0)])
                    v, t = _box((L, rng.uniform(6, 12), rng.uniform(4, 16)),
                                (xy[0], xy[1], 0.0), h)
                    b.add(v, t, 0, col, texture=0.08, reflectivity=0.4)
                s_b += L + rng.uniform(2, 12)
            for s_p in np.arange(rng.uniform(0, 25), length, rng.uniform(20, 35)):  # poles
                (xy,), _ = route.at([s_p], sgn * (edge + 0.6))
                m = self.o3d.geometry.TriangleMesh.create_cylinder(0.08, 6.0, resolution=8)
                v, t = _legacy_to_arrays(m)
                v = v + [xy[0], xy[1], 3.0 + base_z]
                b.add(v, t, 0, (0.45, 0.45, 0.45), texture=0.03, reflectivity=0.5)
            for s_c in np.arange(rng.uniform(5, 40), length, rng.uniform(30, 70)):  # cars
                if any(abs(o.s - s_c) < 6 for o in obstacles):
                    continue
                lat = sgn * (half - 1.0) if rng.random() < 0.5 else sgn * (edge + 2.5)
                z = 0.0 if abs(lat) < half else base_z
                (xy,), (h,) = route.at([s_c], lat)
                col = rng.uniform(0.1, 0.9, 3)
                v1, t1 = _box((4.2, 1.75, 0.9), (xy[0], xy[1], z + 0.25), h)
                v2, t2 = _box((2.2, 1.6, 0.55), (xy[0], xy[1], z + 1.15), h)
                b.add(np.vstack([v1, v2]), np.vstack([t1, t2 + len(v1)]), 0, col,
                      texture=0.04, reflectivity=0.3)
            for s_q in np.arange(rng.uniform(5, 30), length, rng.uniform(25, 60)):  # people
                (xy,), (h,) = route.at([s_q], sgn * (edge + rng.uniform(0.5, 2.0)))
                v, t = _box((0.35, 0.5, 1.7), (xy[0], xy[1], base_z if self.curbs else 0.0),
                            h)
                b.add(v, t, 0, rng.uniform(0.1, 0.7, 3), texture=0.05, reflectivity=0.25)

    def sun(self) -> np.ndarray:
        el = np.radians(self.rng.uniform(*self.p.sun_elevation_deg))
        az = self.rng.uniform(0, 2 * np.pi)
        return snap([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)],
                    DIRECTION_STEP)

    def lighting(self) -> tuple[float, float, float]:
        """(ambient, direct, exposure) of the sequence."""
        c = float(self.rng.uniform(*self.p.overcast))
        return 0.35 + 0.40 * c, 0.75 - 0.45 * c, float(self.rng.uniform(*self.p.exposure))


def build_world(rng: np.random.Generator, *, length: float, curbs: bool, curvy: bool,
                ego_s_range: tuple[float, float], ego_lateral: float,
                params: SceneParams | None = None, shadows: bool = True) -> World:
    """Build one sequence's scene.

    Parameters
    ----------
    rng : the sequence's random generator (everything below draws from it, in order).
    length : route length [m]; covers the ego path plus 70 m ahead.
    curbs : elevated curbs and sidewalks, or road flush with the ground.
    curvy : bends in the route.
    ego_s_range : the arc-length interval the vehicle drives [m] (obstacles are placed
        ahead of it).
    ego_lateral : the vehicle's lateral offset (left +) [m].
    params : the scene's distributions (:class:`SceneParams`).
    shadows : compute the ground shadow map (only the camera needs it).

    Explained in ``notebooks/01_tour_of_the_data.ipynb``.
    """
    sc = _Scene(rng, import_open3d(), params or SceneParams(), length, curbs, curvy)
    sc.add_road()
    sc.add_decals(ego_s_range)
    obstacles = sc.add_obstacles(ego_s_range, ego_lateral)
    sc.add_surroundings(obstacles)
    sun = sc.sun()
    ambient, direct, exposure = sc.lighting()
    noise = (_noise_tile(rng, 512, 4), _noise_tile(rng, 256, 8))
    shadow, origin, cell = _shadow_map(sc.b.scene, sc.o3d, sc.route, sun) if shadows else (
        None, (0.0, 0.0), 0.1)
    return World(scene=sc.b.scene, table=sc.b.table.arrays(), route=sc.route,
                 obstacles=obstacles, curbs=curbs, curb_height=sc.curb_h, sun=sun,
                 noise=noise, num_geometries=len(sc.b.table.label), ambient=ambient,
                 direct=direct, exposure=exposure, shadow=shadow, shadow_origin=origin,
                 shadow_cell=cell, corners=np.concatenate(sc.b.corners),
                 first_triangle=np.cumsum([0] + [len(c) for c in sc.b.corners]))
