"""The losses of the extrinsics refinement, for all samples at once (torch).

Every sample (one annotated obstacle of one frame, or one frame) brings LiDAR points and a
mask. :class:`PackedSamples` stores them in flat tensors, so that one refinement step is a
few vectorised operations whatever the number of samples:

* the distance transform of each mask, cropped to the mask's box plus ``margin`` px and
  sampled bilinearly at the projected points (a point outside the crop gets the value at
  the crop border plus its distance to the border: an upper bound, at most sqrt(2) times
  the true distance, and exact wherever the loss is small);
* the mask's extent per row (leftmost and rightmost pixel) and per column (top and bottom
  pixel), interpolated linearly at a projected position;
* for each LiDAR segment (the points of one ring on one obstacle) its two extreme-azimuth
  points: where the scan line enters and leaves the obstacle.

Three quantities come out of :meth:`PackedSamples.terms`:

``hausdorff``
    per point, the distance [px] of its projection to the mask, 0 inside: the paper's
    directed Hausdorff term (reduced per sample by max, soft max or mean).
``centre``
    per segment, the horizontal offset [px] between the middle of its two end points and
    the middle of the mask's row where they project. A scan line that crosses an obstacle
    enters and leaves it within one azimuth step of its two edges, so at the true extrinsics
    this offset is zero up to a fraction of a step, with no sign preferred.
``slack``
    per point, its vertical distance [px] inside the mask's column (negative outside):
    ``min(v - top(u), bottom(u) - v)``.

Why the two extra terms: the Hausdorff term is zero as soon as every point is inside its
mask, so every T in that region is a minimum and the optimiser stops wherever it first
enters it. ``centre`` pins the horizontal directions to a point, and maximising the smallest
``slack`` (a soft minimum over all points) puts the vertical directions in the middle of the
region instead of at its edge. Measured on the course data they did not lower the error
that remains (roll about the optical axis, which obstacles ahead barely observe), so
:func:`smallobs_lite.extrinsics.refine.refine_extrinsics` leaves them off by default.

Explained in ``notebooks/05_hausdorff_calibration.ipynb``.
"""

from __future__ import annotations

import numpy as np

__all__ = ["CROP_MARGIN", "distance_transform", "PackedSamples", "Terms", "pack",
           "geman_mcclure", "saturating_l1", "ROBUST"]

#: How far [px] around a mask's box its distance transform is kept exact and packed: a
#: point farther out is far from converged, and only needs a value that grows outwards.
CROP_MARGIN = 64
#: Points nearer the camera plane than this [m] count as behind it for the loss: they pay
#: the image diagonal plus a penalty growing with the depth they lack, where a projection
#: would grow without bound as the depth nears 0. A margin of its own, wider than
#: ``geometry.project``'s ``min_depth`` (0.1 m), which only decides visibility.
MIN_DEPTH_M = 0.5


def distance_transform(mask: np.ndarray, margin: int | None = None) -> np.ndarray:
    """Euclidean distance [px] of every pixel to the nearest True pixel of ``mask``.

    Parameters
    ----------
    mask : (H, W) bool. Returns (H, W) float32, 0 on the mask.
    margin : None (default): exact everywhere. A number of pixels (>= 0): exact within the
        mask's box grown by ``margin`` (every mask pixel lies in it, so the crop's
        transform is the image's); beyond it, the value at the nearest pixel of that box
        plus the distance to the box, the same extension :class:`PackedSamples` uses: an
        upper bound, at most sqrt(2) times the true distance. Several times faster for a
        small mask in a large image.
    """
    from scipy.ndimage import distance_transform_edt

    m = np.asarray(mask, dtype=bool)
    if not m.any():
        raise ValueError("distance_transform: the mask is empty")
    if margin is None:
        return distance_transform_edt(~m).astype(np.float32)
    if isinstance(margin, bool) or not isinstance(margin, (int, np.integer)) or margin < 0:
        raise ValueError(f"distance_transform: margin must be a pixel count >= 0 or None, "
                         f"got {margin!r}")
    H, W = m.shape
    ys, xs = np.nonzero(m)
    y0, y1 = max(ys.min() - margin, 0), min(ys.max() + margin, H - 1)
    x0, x1 = max(xs.min() - margin, 0), min(xs.max() + margin, W - 1)
    crop = distance_transform_edt(~m[y0:y1 + 1, x0:x1 + 1]).astype(np.float32)
    yy, xx = np.arange(H), np.arange(W)
    cy, cx = np.clip(yy, y0, y1), np.clip(xx, x0, x1)
    out = crop[(cy - y0)[:, None], (cx - x0)[None, :]]
    dy, dx = (yy - cy).astype(np.float32), (xx - cx).astype(np.float32)
    out += np.sqrt(dy[:, None] ** 2 + dx[None, :] ** 2)
    return out


def _extent(mask: np.ndarray, axis: int) -> tuple[np.ndarray, np.ndarray]:
    """First and last True index along ``axis`` for every line of ``mask`` (rows for
    axis=1, columns for axis=0); lines without a True pixel are interpolated from their
    neighbours (beyond the ends: the end value)."""
    has = mask.any(axis=axis)
    n = mask.shape[axis]
    first = np.argmax(mask, axis=axis).astype(np.float64)
    last = (n - 1 - np.argmax(np.flip(mask, axis=axis), axis=axis)).astype(np.float64)
    idx = np.arange(len(has))
    good = np.flatnonzero(has)
    return (np.interp(idx, good, first[good]), np.interp(idx, good, last[good]))


class Terms:
    """Per-point and per-segment values for one T (torch tensors, see the module)."""

    def __init__(self, hausdorff, centre, slack):
        self.hausdorff, self.centre, self.slack = hausdorff, centre, slack


class PackedSamples:
    """All samples of a refinement in flat tensors.

    Parameters
    ----------
    samples : list of CalibSample (points (M, 3) LiDAR frame, mask (H, W) bool, dt).
    width, height : image size [px].
    margin : crop margin [px] around each mask's box.
    distortion : (5,) the camera's OpenCV distortion (k1, k2, p1, p2, k3) or None: the
        projection is :func:`smallobs_lite.geometry.project`'s model, lens and skew
        included, so that samples are chosen and scored with one camera model.
    """

    def __init__(self, samples, width: int, height: int, margin: int = CROP_MARGIN,
                 distortion=None):
        import torch

        self.width, self.height = int(width), int(height)
        d = None if distortion is None else np.asarray(distortion, np.float64).ravel()
        self.distortion = None if d is None or not np.any(d) else tuple(float(v) for v in d)
        self.n = len(samples)
        pts, sid, flat, geo, rows, cols, seg_a, seg_b = [], [], [], [], [], [], [], []
        normals = []
        off_dt = off_r = off_c = n_pts = 0
        for i, s in enumerate(samples):
            ys, xs = np.nonzero(s.mask)
            x0, x1 = max(xs.min() - margin, 0), min(xs.max() + margin, width - 1)
            y0, y1 = max(ys.min() - margin, 0), min(ys.max() + margin, height - 1)
            # Bilinear lookup needs two samples per axis.
            x1, y1 = max(x1, min(x0 + 1, width - 1)), max(y1, min(y0 + 1, height - 1))
            crop = np.asarray(s.dt[y0:y1 + 1, x0:x1 + 1], np.float32)
            m = s.mask[y0:y1 + 1, x0:x1 + 1]
            h, w = crop.shape
            left, right = _extent(m, axis=1)
            top, bottom = _extent(m, axis=0)
            flat.append(crop.ravel())
            rows.append(np.stack([left + x0, right + x0], 1))
            cols.append(np.stack([top + y0, bottom + y0], 1))
            geo.append((x0, y0, w, h, off_dt, off_r, off_c))
            off_dt, off_r, off_c = off_dt + h * w, off_r + h, off_c + w
            p = np.asarray(s.points, np.float64)[:, :3]
            pts.append(p)
            sid.append(np.full(len(p), i))
            nrm = getattr(s, "normals", None)
            normals.append(np.full((len(p), 2), np.nan) if nrm is None else
                           np.asarray(nrm, np.float64).reshape(len(p), 2))
            rings = getattr(s, "rings", None)
            if rings is not None and len(p):
                az = np.arctan2(p[:, 1], p[:, 0])
                for r in np.unique(rings):
                    j = np.flatnonzero(rings == r)
                    seg_a.append(n_pts + j[np.argmax(az[j])])
                    seg_b.append(n_pts + j[np.argmin(az[j])])
            n_pts += len(p)
        g = np.array(geo, np.int64).reshape(-1, 7)
        sid = np.concatenate(sid) if sid else np.zeros(0, np.int64)
        t = torch.as_tensor
        self.points = t(np.vstack(pts) if pts else np.zeros((0, 3)))
        self.sid = t(sid.astype(np.int64))
        self.counts = t(np.bincount(sid, minlength=self.n).astype(np.float64))
        # float32 storage (the gathered values are cast): a road-edge sample's crop spans
        # most of the image.
        self.dt = t(np.concatenate(flat) if flat else np.zeros(0, np.float32))
        #: (N, 2) unit normal along which each point is measured (road-edge points), NaN
        #: for points measured in both directions (obstacle points).
        self.normals = np.vstack(normals) if normals else np.zeros((0, 2))
        self.rows = t(np.vstack(rows) if rows else np.zeros((0, 2)))
        self.cols = t(np.vstack(cols) if cols else np.zeros((0, 2)))
        gp = g[sid] if len(sid) else np.zeros((0, 7), np.int64)
        self._g = {k: t(gp[:, j]) for j, k in enumerate(("x0", "y0", "w", "h", "dt", "r", "c"))}
        self.seg_a = t(np.array(seg_a, np.int64))
        self.seg_b = t(np.array(seg_b, np.int64))

    @property
    def n_segments(self) -> int:
        return int(self.seg_a.numel())

    def project(self, K, T, z_min: float = MIN_DEPTH_M):
        """Pixel coordinates (u, v), depth z and the in-front mask of every point: the
        pinhole with skew and, when the camera has one, OpenCV's radial-tangential lens
        (the model of :func:`smallobs_lite.geometry.project`), differentiable."""
        import torch

        Xc = self.points @ T[:3, :3].T + T[:3, 3]
        z = Xc[:, 2]
        front = z > z_min
        zs = torch.where(front, z, torch.ones_like(z))
        x, y = Xc[:, 0] / zs, Xc[:, 1] / zs
        if self.distortion is not None:
            k1, k2, p1, p2, k3 = self.distortion
            r2 = x * x + y * y
            radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
            x, y = (x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x),
                    y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y)
        return K[0, 0] * x + K[0, 1] * y + K[0, 2], K[1, 1] * y + K[1, 2], z, front

    def terms(self, K, T, z_min: float = MIN_DEPTH_M, extras: bool = True) -> Terms:
        """The three quantities of the module docstring at ``T`` (torch, differentiable).

        ``extras=False`` computes the Hausdorff term only (``centre`` and ``slack`` are
        None): the paper's loss, the refinement's default, needs nothing else.
        """
        import torch

        g = self._g
        u, v, z, front = self.project(K, T, z_min)
        lx, ly = u - g["x0"], v - g["y0"]
        wm1, hm1 = (g["w"] - 1).to(u.dtype), (g["h"] - 1).to(u.dtype)
        cx = torch.minimum(torch.clamp(lx, min=0.0), wm1)
        cy = torch.minimum(torch.clamp(ly, min=0.0), hm1)
        ix = torch.minimum(cx.detach().floor(), wm1 - 1).long()
        iy = torch.minimum(cy.detach().floor(), hm1 - 1).long()
        fx, fy = cx - ix, cy - iy
        base = g["dt"] + iy * g["w"] + ix
        d00, d01 = self.dt[base].double(), self.dt[base + 1].double()
        d10, d11 = self.dt[base + g["w"]].double(), self.dt[base + g["w"] + 1].double()
        bil = (d00 * (1 - fx) + d01 * fx) * (1 - fy) + (d10 * (1 - fx) + d11 * fx) * fy
        out = torch.sqrt((lx - cx) ** 2 + (ly - cy) ** 2 + 1e-12) - 1e-6
        diag = float(np.hypot(self.width, self.height))
        hd = torch.where(front, bil + out, diag + (z_min - z) * K[0, 0])
        if not extras:
            return Terms(hd, None, None)

        # Column extent at the projected column, row extent at the segment's mean row.
        top = _interp(self.cols[:, 0], g["c"], cx, wm1)
        bottom = _interp(self.cols[:, 1], g["c"], cx, wm1)
        slack = torch.where(front, torch.minimum(v - top, bottom - v), -hd)
        a, b = self.seg_a, self.seg_b
        if a.numel():
            vm = 0.5 * (cy[a] + cy[b])
            mid = 0.5 * (_interp(self.rows[:, 0], g["r"][a], vm, hm1[a])
                         + _interp(self.rows[:, 1], g["r"][a], vm, hm1[a]))
            centre = 0.5 * (u[a] + u[b]) - mid
        else:
            centre = u.new_zeros(0)
        return Terms(hd, centre, slack)

    def reduce(self, values, kind: str, beta: float, weights=None):
        """Per-sample reduction of per-point ``values`` ("hard" max, "smooth" log-mean-exp,
        "mean"), averaged over samples (``weights``: (n,) sample weights, e.g. a
        minibatch indicator)."""
        import torch

        n = self.n
        if kind == "mean":
            per = torch.zeros(n, dtype=values.dtype).index_add(0, self.sid, values) / \
                self.counts.clamp(min=1)
        else:
            mx = torch.full((n,), -np.inf, dtype=values.dtype).scatter_reduce(
                0, self.sid, values, "amax", include_self=True)
            if kind == "hard":
                per = mx
            else:
                # Soft maximum: log-mean-exp lies between the mean and the max and tends
                # to the max as beta grows; every point receives some gradient.
                m = mx.detach()
                e = torch.exp(beta * (values - m[self.sid]))
                s = torch.zeros(n, dtype=values.dtype).index_add(0, self.sid, e)
                per = m + torch.log(s / self.counts.clamp(min=1)) / beta
        if weights is None:
            return per.mean()
        return (per * weights).sum() / weights.sum()


def pack(samples, width: int, height: int, distortion=None):
    """The obstacle samples and the road-edge samples (``kind == "edge"``) of a list, each
    packed (:class:`PackedSamples`, with the camera's ``distortion``), or None where the
    list has none of that kind."""
    obs = [s for s in samples if getattr(s, "kind", "obstacle") != "edge"]
    edge = [s for s in samples if getattr(s, "kind", "obstacle") == "edge"]
    return (PackedSamples(obs, width, height, distortion=distortion) if obs else None,
            PackedSamples(edge, width, height, distortion=distortion) if edge else None)


def geman_mcclure(d, scale: float):
    """Robust cost of a distance ``d`` [px]: ``scale d^2 / (d^2 + scale^2)``, ~d^2/scale
    near 0, saturating at ``scale`` px (an outlier costs a constant and pulls nothing).

    Its pull vanishes near 0 as well: a point 1 px off pulls with slope 2/scale, so a term
    built on it resists a small shift far less than the obstacle term (slope 1) pulls."""
    return scale * d * d / (d * d + scale * scale)


def saturating_l1(d, scale: float):
    """Robust cost of a distance ``d`` [px] >= 0: ``scale d / (d + scale)``, ~d near 0 (slope
    1, as the obstacle term's pixel distances), saturating at ``scale`` px: its pull falls as
    ``(scale / (d + scale))^2``, to 1/10 at d = 2.2 scale."""
    return scale * d / (d + scale)


#: The robust costs of the road-edge term, by name (``RefineParams.edge_rho``).
ROBUST = {"saturating-l1": saturating_l1, "geman-mcclure": geman_mcclure}


def _interp(table, offset, x, xmax):
    """Linear interpolation of ``table[offset + x]`` for fractional ``x`` in [0, xmax]."""
    import torch

    i0 = torch.minimum(x.detach().floor(), torch.clamp(xmax - 1, min=0)).long()
    f = x - i0
    i1 = torch.minimum(i0 + 1, xmax.long())
    return table[offset + i0] * (1 - f) + table[offset + i1] * f
