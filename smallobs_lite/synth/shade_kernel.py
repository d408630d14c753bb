"""The compiled engine of the camera's shading (numba), for
:func:`smallobs_lite.synth.sensors.render_camera`.

The same per-pixel arithmetic as the torch code in ``sensors._shade_torch``, every float32
product, sum, comparison and clamp in the same order, in three passes over the pixels
instead of some fifty: the torch code reads and writes a full-frame array at every step,
and on 2 cores those passes, not the arithmetic, were most of the shading's time. The
exponential, the power and the texture and shadow lookups between the passes stay torch's
and OpenCV's, on the same arrays, so both engines give the same bytes; the test suite
checks it. No fast-math: numba then neither reorders nor fuses (no FMA) float operations
(checked in the LLVM IR and the machine code: scalar instructions, not vectorised).

Why a compiled engine: for speed only (the synthetic generator's frame rate). Read
``sensors._shade_torch`` to learn the shading.

Explained in ``notebooks/01_tour_of_the_data.ipynb``.
"""

from __future__ import annotations

import numpy as np

__all__ = ["kernels"]

_KERNELS = None


def _build():
    from numba import njit

    u = np.uint64

    @njit(cache=True, nogil=True)
    def surface(s, e, t_hit, D, n, gid_raw, miss, label_of, ground_of, inst_of, texamp_of,
                c, shadows, gid, flags, obstacle_hit, negsq, fu, fv, cu, cv, su, sv,
                diffuse, texamp, label, inst, depth):
        """Pixels [s, e) (of ``t_hit``, ``D`` (3, N), normals ``n`` (N, 3), ``gid_raw``):
        the surface point, its attributes, the texture and shadow-map
        coordinates, the argument of the fine octave's fade and the Lambert term.

        ``c`` (float32): origin x, y, z; 17.3; 11.1; the fade's scale; 25; 2; the fine
        tile's 1/n and n; the coarse tile's 1/n and n; sun x, y, z; clamp(sun z, min=0);
        curb height + 0.03; shadow origin x, y; 1 / shadow cell.
        ``flags`` bit 0: hit; bit 1: on the ground below the curb (shadow map);
        ``obstacle_hit``: a hit obstacle (one shadow ray each)."""
        zero = np.float32(0.0)
        for i in range(s, e):
            th = t_hit[i]
            found = np.isfinite(th)
            g = np.int64(gid_raw[i]) if found else miss
            gid[i] = g
            lab = label_of[u(g)]
            grd = ground_of[u(g)]
            label[i] = lab
            inst[i] = inst_of[u(g)]
            texamp[i] = texamp_of[u(g)]
            depth[i] = th if found else np.float32(np.inf)
            ts = th if found else zero
            dx, dy, dz = D[0, i], D[1, i], D[2, i]
            px = ts * dx + c[0]
            py = ts * dy + c[1]
            pz = ts * dz + c[2]
            obstacle = lab >= 2
            flat = obstacle and grd
            fl = np.float32(1.0) if flat else zero
            if grd:
                a = px + c[3] * fl
                b = py + c[4] * fl
            else:
                a = px + py
                b = pz
            x = ts * c[5]
            negsq[i] = -(x * x)
            # Texture coordinates wrapped into [0, n), as sensors._sample_wrap does.
            x = a * c[6]
            fu[i] = x - np.floor(x * c[8]) * c[9]
            x = b * c[6]
            fv[i] = x - np.floor(x * c[8]) * c[9]
            x = a * c[7]
            cu[i] = x - np.floor(x * c[10]) * c[11]
            x = b * c[7]
            cv[i] = x - np.floor(x * c[10]) * c[11]
            n0, n1, n2 = n[i, 0], n[i, 1], n[i, 2]
            ndotd = n0 * dx + n1 * dy + n2 * dz
            ndots = n0 * c[12] + n1 * c[13] + n2 * c[14]
            d = -ndots if ndotd > 0 else ndots
            if d < zero:
                d = zero
            if flat:
                d = c[15]
            diffuse[i] = d
            f = np.uint8(1) if found else np.uint8(0)
            if shadows:
                if found and not obstacle and pz < c[16]:
                    f |= np.uint8(2)
                su[i] = (px - c[17]) * c[19]
                sv[i] = (py - c[18]) * c[19]
            obstacle_hit[i] = found and obstacle
            flags[i] = f

    @njit(cache=True, nogil=True)
    def gain(s, e, flags, w_fine, fine, coarse, lit, diffuse, texamp, dz, k, out):
        """Pixels [s, e): the gain before gamma, clamped at zero. ``k`` (float32): 0.6,
        0.4, ambient, direct, 0.9, 0.1, exposure; ``lit`` is read where flags bit 1."""
        zero = np.float32(0.0)
        one = np.float32(1.0)
        for i in range(s, e):
            tex = k[0] * w_fine[i] * fine[i]
            tex = tex + k[1] * coarse[i]
            f = flags[i]
            d = diffuse[i]
            if f & np.uint8(2):
                d = d * lit[i]
            if f & np.uint8(1):
                g = (one + texamp[i] * tex) * (k[2] + k[3] * d)
            else:
                z = dz[i]
                if z < zero:
                    z = zero
                if z > one:
                    z = one
                g = k[4] + k[5] * z
            g = g * k[6]
            if g < zero:
                g = zero
            out[i] = g

    @njit(cache=True, nogil=True)
    def colour(s, e, gid, rgb_of, g, img):
        """Pixels [s, e): the uint8 RGB of sRGB colour times gain, clamped to [0, 255]."""
        for i in range(s, e):
            gg = g[i]
            for ch in range(3):
                v = rgb_of[ch, u(gid[i])] * gg
                if v < np.float32(0.0):
                    v = np.float32(0.0)
                if v > np.float32(255.0):
                    v = np.float32(255.0)
                img[i, ch] = np.uint8(v)

    return surface, gain, colour


def kernels():
    """The three compiled passes (surface, gain, colour), built on first use (numba
    compiles them once, about 2 s, then loads them from its cache). Needs numba:
    ``sensors.shading_engine()`` says whether it is used."""
    global _KERNELS
    if _KERNELS is None:
        _KERNELS = _build()
    return _KERNELS
