"""Exact references for every compositing method, in float64.

Inside one trilinear cell (between the planes through voxel centres) the density along a
ray is a cubic polynomial in t: a product of three linear interpolation weights. Outside
[0.5, n - 0.5] in index space clamp-to-edge makes the field constant along that axis,
which the same construction handles (the weight along the axis is constant there). So a
ray's density is a chain of cubics, one per *segment* (the chord cut at every crossing of
a voxel-centre plane), and each method's exact answer follows:

- maximum: the largest value of each cubic (at an end or where its derivative vanishes);
- average: the integral of each cubic (exact) over the chord's length;
- first: the first root of ``d(t) = Y`` in order along the ray (bracketed bisection on the
  monotone pieces of each cubic, to rounding);
- accumulate: the emission-absorption integral ``C = int T sigma rgb dt``,
  ``T = exp(-int sigma)``, ``sigma = -ln(1 - a(d)) / reference_distance``, which accumulate
  with opacity correction converges to as the sample distance shrinks. Each segment is cut
  where ``d(t)`` crosses a transfer-function key (``a(d)`` and ``rgb(d)`` are piecewise
  linear in ``d``), and integrated with adaptive 8-point Gauss-Legendre panels (optical
  depth at the nodes by spectral integration), to 1e-6 or better. ``a = 1`` on a stretch
  of the ray makes it opaque there. The opacity cutoff is honoured as the core's limit: the
  integral stops where ``O`` reaches the cutoff.

Rays are processed in batches (all segments of all rays as flat arrays), so whole reference
images are affordable: 64 x 64 of a 64^3 volume takes well under a second, 48 x 48 of a
256^3 one about a second.

Densities are those of :class:`raycast_core.volume.Volume` (stored value mapped by the
volume's range, clipped to [0, 1]) computed in float64.

Examples
--------
>>> import numpy as np
>>> from raycast_core.volume import Volume
>>> vol = Volume(np.array([[[0.0]], [[1.0]]]))          # 2x1x1: x in [-1, 1]
>>> round(exact_average(vol, (-2, 0, 0), (1, 0, 0)), 12)   # 0 on [-1,-0.5], ramp, 1 on [0.5,1]
0.5
>>> exact_maximum(vol, (-2, 0, 0), (1, 0, 0)).density
1.0
>>> round(exact_first(vol, (-2, 0, 0), (1, 0, 0), 0.75), 12)   # density 0.75 at x = 0.25
2.25
"""

from typing import NamedTuple, Optional

import numpy as np
from numpy.polynomial import legendre as _leg

from .sampling import _Sampler, _cut_at_planes, _group_order, _to_index, intersect_box
from .settings import Settings

__all__ = ["exact_maximum", "exact_average", "exact_first", "exact_accumulate",
           "reference_render", "reference_rays", "first_hits", "ray_segments",
           "Segments", "Maximum", "Accumulated"]

# rays per batch in the whole-image functions (bounds the memory of the flat arrays)
_RAY_CHUNK = 1024
# panels per evaluation batch in the adaptive quadrature
_PANEL_CHUNK = 1 << 16
_BISECT_STEPS = 60


class Maximum(NamedTuple):
    """The exact maximum density along a chord and the (first) ``t`` where it is reached."""
    density: float
    t: float


class Accumulated(NamedTuple):
    """The emission-absorption integral of one ray (before the background).

    color : ndarray (3,), premultiplied C; opacity : O; termination_t : where O reached
    the opacity cutoff (or the ray became opaque), else None.
    """
    color: np.ndarray
    opacity: float
    termination_t: Optional[float]


# -- polynomials (coefficient arrays (M, k), lowest degree first, in a local s in [0, 1]) --------
def _polymul(a, b):
    out = np.zeros((a.shape[0], a.shape[1] + b.shape[1] - 1))
    for i in range(a.shape[1]):
        for j in range(b.shape[1]):
            out[:, i + j] += a[:, i] * b[:, j]
    return out


def _horner(c, s):
    """Evaluate polynomials ``c`` (M, 4) at ``s`` (M,) or (M, k)."""
    if s.ndim == 2:
        c = c[:, None, :]
    return ((c[..., 3] * s + c[..., 2]) * s + c[..., 1]) * s + c[..., 0]


def _reparam(c, p, q):
    """Coefficients of ``P(p + q x)`` for cubics ``c`` (M, 4); ``p``, ``q`` shape (M,)."""
    c0, c1, c2, c3 = c.T
    return np.stack([c0 + p * (c1 + p * (c2 + p * c3)),
                     q * (c1 + p * (2.0 * c2 + 3.0 * p * c3)),
                     q * q * (c2 + 3.0 * p * c3),
                     q * q * q * c3], axis=1)


def _critical_points(c):
    """Roots of ``P'`` in (0, 1), shape (M, 2), sorted; absent roots are 1.0."""
    A, B, C = 3.0 * c[:, 3], 2.0 * c[:, 2], c[:, 1]
    disc = B * B - 4.0 * A * C
    out = np.ones((c.shape[0], 2))
    with np.errstate(divide="ignore", invalid="ignore"):
        sq = np.sqrt(np.maximum(disc, 0.0))
        q = -0.5 * (B + np.where(B >= 0, sq, -sq))
        r1 = np.where(A != 0, q / A, np.nan)
        r2 = np.where(q != 0, C / q, np.nan)
        lin = np.where(B != 0, -C / B, np.nan)   # A == 0: P' is linear
    quad = (A != 0) & (disc >= 0)
    r1 = np.where(quad, r1, np.where(A == 0, lin, np.nan))
    r2 = np.where(quad, r2, np.nan)
    for k, r in enumerate((r1, r2)):
        ok = np.isfinite(r) & (r > 0.0) & (r < 1.0)
        out[:, k] = np.where(ok, r, 1.0)
    out.sort(axis=1)
    return out


def _piece_bounds(c):
    """Ends of the (up to 3) monotone pieces of each cubic on [0, 1]: shape (M, 4)."""
    cp = _critical_points(c)
    return np.column_stack([np.zeros(len(c)), cp, np.ones(len(c))])


def _bisect(c, level, lo, hi):
    """Root of ``P = level`` on rising pieces [lo, hi] with ``P(lo) < level <= P(hi)``.

    Returns the upper end of the final bracket, so ``P(root) >= level`` up to rounding.
    """
    lo, hi = lo.copy(), hi.copy()
    for _ in range(_BISECT_STEPS):
        mid = 0.5 * (lo + hi)
        above = np.clip(_horner(c, mid), 0.0, 1.0) >= level
        hi = np.where(above, mid, hi)
        lo = np.where(above, lo, mid)
    return hi


def _level_crossings(c, level):
    """Points in (0, 1) where cubics ``c`` (M, 4) cross ``level``: (segment index, s)."""
    b = _piece_bounds(c)
    f = _horner(c, b) - level            # (M, 4)
    segs, ss = [], []
    for k in range(3):
        lo, hi = b[:, k], b[:, k + 1]
        flo, fhi = f[:, k], f[:, k + 1]
        cross = (hi > lo) & (((flo < 0) & (fhi > 0)) | ((flo > 0) & (fhi < 0)))
        idx = np.flatnonzero(cross)
        if idx.size:
            rising = fhi[idx] > 0
            # bisection keeping the bracket [a, b] with f(a) < 0 <= f(b) for rising pieces
            a, z = lo[idx].copy(), hi[idx].copy()
            cc = c[idx]
            for _ in range(_BISECT_STEPS):
                m = 0.5 * (a + z)
                above = _horner(cc, m) >= level
                to_z = above == rising       # the root lies in [a, m]
                z = np.where(to_z, m, z)
                a = np.where(to_z, a, m)
            segs.append(idx)
            ss.append(0.5 * (a + z))
    if segs:
        return np.concatenate(segs), np.concatenate(ss)
    return np.zeros(0, np.intp), np.zeros(0)


# -- segments -------------------------------------------------------------------------------
class Segments:
    """The chords of a batch of rays cut into pieces on which the density is one cubic.

    Attributes
    ----------
    origins, directions : ndarray (R, 3)
        World rays (directions unit length); ``t`` is the world distance along them.
    t_in, t_out : ndarray (R,)
    hit : ndarray of bool (R,)
    ray : ndarray of int (M,)
        The ray of each segment; segments are sorted by ray, then by ``t``.
    ta, tb : ndarray (M,)
        Segment ends.
    coef : ndarray (M, 4)
        Density (unclipped: clip to [0, 1] for the volume's density) as a cubic in the
        local parameter ``s = (t - ta) / (tb - ta)`` in [0, 1].
    """

    def __init__(self, origins, directions, t_in, t_out, hit, ray, ta, tb, coef):
        self.origins, self.directions = origins, directions
        self.t_in, self.t_out, self.hit = t_in, t_out, hit
        self.ray, self.ta, self.tb, self.coef = ray, ta, tb, coef

    @property
    def n_rays(self):
        return len(self.t_in)

    def split(self, levels):
        """Segments cut where the cubic crosses any of ``levels``; clipped parts (outside
        [0, 1]) are replaced by the constants 0 and 1."""
        levels = np.unique(np.concatenate([np.asarray(levels, np.float64), [0.0, 1.0]]))
        c = self.coef
        b = _piece_bounds(c)
        vals = _horner(c, b)
        lo, hi = vals.min(axis=1), vals.max(axis=1)
        seg_parts, s_parts = [np.arange(len(c)), np.arange(len(c))], [np.zeros(len(c)),
                                                                       np.ones(len(c))]
        for level in levels:
            cand = np.flatnonzero((lo < level) & (hi > level))
            if cand.size:
                i, s = _level_crossings(c[cand], level)
                seg_parts.append(cand[i])
                s_parts.append(s)
        seg = np.concatenate(seg_parts)
        s = np.concatenate(s_parts)
        order = _group_order(seg, s)
        seg, s = seg[order], s[order]
        same = seg[1:] == seg[:-1]
        keep = same & (s[1:] > s[:-1])
        parent = seg[:-1][keep]
        sa, sb = s[:-1][keep], s[1:][keep]
        h = self.tb[parent] - self.ta[parent]
        ta = self.ta[parent] + sa * h
        tb = np.where(sb >= 1.0, self.tb[parent], self.ta[parent] + sb * h)
        coef = _reparam(c[parent], sa, sb - sa)
        mid = _horner(coef, np.full(len(coef), 0.5))
        coef[mid < 0.0] = 0.0
        one = mid > 1.0
        coef[one] = 0.0
        coef[one, 0] = 1.0
        return Segments(self.origins, self.directions, self.t_in, self.t_out, self.hit,
                        self.ray[parent], ta, tb, coef)

    def extrema(self):
        """Per segment: (min, max, s of the max) of the clipped density."""
        b = _piece_bounds(self.coef)
        v = np.clip(_horner(self.coef, b), 0.0, 1.0)
        j = v.argmax(axis=1)
        rows = np.arange(len(v))
        return v.min(axis=1), v[rows, j], b[rows, j]


def ray_segments(volume, origins, directions):
    """Cut rays into segments on which the trilinear density is one cubic.

    Parameters
    ----------
    volume : Volume
    origins, directions : array_like, shape (R, 3) or (3,)
        World space; directions are normalised (``t`` is in world units, as in the core).

    Returns
    -------
    Segments
    """
    o = np.atleast_2d(np.asarray(origins, np.float64))
    d = np.atleast_2d(np.asarray(directions, np.float64))
    o, d = np.broadcast_arrays(o, d)
    if not (np.all(np.isfinite(o)) and np.all(np.isfinite(d))):
        raise ValueError("ray origins and directions must be finite")
    norm = np.linalg.norm(d, axis=1, keepdims=True)
    if np.any(norm == 0):
        raise ValueError("ray directions must be non-zero")
    d = d / norm
    o = np.ascontiguousarray(o)
    oi, di = _to_index(volume, o, d)
    shape = np.asarray(volume.shape, np.float64)
    t_in, t_out, hit = intersect_box(oi, di, np.zeros(3), shape)
    hits = np.flatnonzero(hit)
    # pieces between the planes of voxel centres: the density is one cubic in each
    i, ta, tb = _cut_at_planes(oi[hits], di[hits], t_in[hits], t_out[hits], 1.0, 0.5, shape)
    ray = hits[i]
    coef = _cell_cubics(volume, oi[ray], di[ray], ta, tb)
    return Segments(o, d, t_in, t_out, hit, ray, ta, tb, coef)


def _cell_cubics(volume, oi, di, ta, tb):
    """The density cubic of each segment (which lies in one cell of every axis)."""
    return _cubics(*_cell_corners(volume, oi, di, ta, tb))


def _cell_corners(volume, oi, di, ta, tb):
    """The 8 voxels of each segment's cell, float64 (2, 2, 2, M) by (x, y, z) corner, and
    per axis the upper voxel's weight across the segment, (M, 2): p + q s for s in [0, 1]."""
    tm = 0.5 * (ta + tb)
    sampler = _Sampler.of(volume)
    idx, fr = [], []
    for a in range(3):
        n = volume.shape[a]
        pm = np.clip(oi[:, a] + tm * di[:, a] - 0.5, 0.0, n - 1)
        i0 = np.clip(np.floor(pm), 0, max(n - 2, 0)).astype(np.intp)
        pa = np.clip(oi[:, a] + ta * di[:, a] - 0.5, 0.0, n - 1) - i0
        pb = np.clip(oi[:, a] + tb * di[:, a] - 0.5, 0.0, n - 1) - i0
        # flat element offsets into the stored data (a take is ~3x a 3-D fancy index)
        st = sampler.strides[a]
        idx.append((i0 * st, np.minimum(i0 + 1, n - 1) * st))
        fr.append(np.column_stack([pa, pb - pa]))
    low, span = float(volume.density_low), float(volume.density_span)
    v = np.empty((2, 2, 2, len(ta)))
    for i in (0, 1):
        for j in (0, 1):
            yz = idx[0][i] + idx[1][j]
            for k in (0, 1):
                vox = sampler.flat.take(yz + idx[2][k])
                v[i, j, k] = (vox.astype(np.float64) - low) / span
    return v, fr


def _cubics(v, fr):
    """The trilinear cubics (M, 4) of corners ``v`` and weights ``fr`` (of _cell_corners)."""
    M = v.shape[-1]
    fx, fy, fz = fr

    def cx(j, k):
        a0 = v[0, j, k][:, None]
        a1 = v[1, j, k][:, None]
        return np.column_stack([a0[:, 0], np.zeros(M)]) + _polymul(fx, a1 - a0)

    def pad(p, k):
        return np.column_stack([p, np.zeros((M, k - p.shape[1]))])

    cy = []
    for k in (0, 1):
        c0, c1 = cx(0, k), cx(1, k)
        cy.append(pad(c0, 3) + _polymul(fy, c1 - c0))
    return pad(cy[0], 4) + _polymul(fz, cy[1] - cy[0])


def _group_starts(ray, n_rays):
    """Index of each ray's first segment (len(ray) for rays without segments)."""
    return np.searchsorted(ray, np.arange(n_rays), side="left")


# -- maximum, average, first ------------------------------------------------------------------
def _maxima(seg):
    """Per ray: (max density, t of its first occurrence); 0 and nan for misses."""
    _, vmax, smax = seg.extrema()
    R = seg.n_rays
    best = np.zeros(R)
    np.maximum.at(best, seg.ray, vmax)
    t_at = seg.ta + smax * (seg.tb - seg.ta)
    is_best = vmax >= best[seg.ray]
    where = np.full(R, np.inf)
    np.minimum.at(where, seg.ray[is_best], t_at[is_best])
    where[~seg.hit] = np.nan
    return best, where


def _averages(seg):
    """Per ray: the mean density along the chord (0 for misses)."""
    s = seg.split(())
    integral = (s.tb - s.ta) * (s.coef @ np.array([1.0, 1 / 2, 1 / 3, 1 / 4]))
    total = np.bincount(s.ray, weights=integral, minlength=seg.n_rays)
    length = seg.t_out - seg.t_in
    return np.where(seg.hit, total / np.where(seg.hit, length, 1.0), 0.0)


def _firsts(seg, Y):
    """Per ray: the first t with density >= Y, and whether there is one."""
    R = seg.n_rays
    _, vmax, _ = seg.extrema()
    reach = vmax >= Y
    first = np.full(R, len(seg.ray))
    np.minimum.at(first, seg.ray[reach], np.flatnonzero(reach))
    found = first < len(seg.ray)
    t = np.full(R, np.nan)
    rays = np.flatnonzero(found)
    if not rays.size:
        return t, found
    j = first[rays]
    c = seg.coef[j]
    b = _piece_bounds(c)
    f = np.clip(_horner(c, b), 0.0, 1.0) - Y
    s = np.full(len(j), np.nan)
    for k in range(3):
        todo = np.isnan(s) & (b[:, k + 1] >= b[:, k]) & (np.maximum(f[:, k], f[:, k + 1]) >= 0)
        at_start = todo & (f[:, k] >= 0)
        s[at_start] = b[at_start, k]
        inner = np.flatnonzero(todo & ~at_start)
        if inner.size:
            s[inner] = _bisect(c[inner], Y, b[inner, k], b[inner, k + 1])
    s = np.where(np.isnan(s), 1.0, s)   # rounding: the max was at the end
    t[rays] = seg.ta[j] + s * (seg.tb[j] - seg.ta[j])
    return t, found


def exact_maximum(volume, origin, direction):
    """The exact maximum density along a ray's chord through the volume.

    Parameters
    ----------
    volume : Volume
    origin, direction : array_like, shape (3,)
        World space; the direction is normalised.

    Returns
    -------
    Maximum or None
        ``(density, t)``: the maximum and the first ``t`` where it is reached; None for
        a ray that misses the box. The method's reference colour is the transfer
        function's premultiplied colour at ``density``.
    """
    seg = ray_segments(volume, origin, direction)
    if not seg.hit[0]:
        return None
    m, t = _maxima(seg)
    return Maximum(float(m[0]), float(t[0]))


def exact_average(volume, origin, direction):
    """The mean density along a ray's chord (its integral over the chord's length).

    The core's average (the mean of the midpoint samples) converges to this as the
    sample distance shrinks. Returns None for a ray that misses the box.
    """
    seg = ray_segments(volume, origin, direction)
    if not seg.hit[0]:
        return None
    return float(_averages(seg)[0])


def exact_first(volume, origin, direction, density_matching_value):
    """The first ``t`` along the ray where the density reaches ``density_matching_value``.

    Roots of each segment's cubic, in order along the ray (``t_in`` when the density
    there is already at or above the value). Returns None when the density never
    reaches it (or the ray misses). The hit position is ``origin + t * direction``
    (normalised direction); the reference colour is the premultiplied f(Y).
    """
    seg = ray_segments(volume, origin, direction)
    t, found = _firsts(seg, float(density_matching_value))
    return float(t[0]) if found[0] else None


def first_hits(volume, origins, directions, density_matching_value):
    """:func:`exact_first` for many rays: ``(t (R,), found (R,), positions (R, 3))``.

    ``t`` and ``positions`` are NaN where nothing is found.
    """
    seg = ray_segments(volume, origins, directions)
    t, found = _firsts(seg, float(density_matching_value))
    return t, found, seg.origins + t[:, None] * seg.directions


# -- accumulate -------------------------------------------------------------------------------
def _gauss_tables(m=8):
    x, w = _leg.leggauss(m)
    xi, wi = 0.5 * (x + 1.0), 0.5 * w
    V = _leg.legvander(x, m - 1)
    I = np.empty((m, m))
    for k in range(m):
        e = np.zeros(m)
        e[k] = 1.0
        I[:, k] = 0.5 * _leg.legval(x, _leg.legint(e, lbnd=-1.0))
    return xi, wi, I @ np.linalg.inv(V)


_XI, _W, _S = _gauss_tables(8)


def _tf_linear(tf, d):
    """Per density: the transfer function's RGBA as ``A0 + A1 * d`` on d's interval (float64)."""
    keys = np.array([r[0] for r in tf.rows], np.float64)
    cols = np.array([r[1] for r in tf.rows], np.float64)
    K = len(keys)
    i = np.clip(np.searchsorted(keys, d, side="right") - 1, 0, K - 1)
    j = np.minimum(i + 1, K - 1)
    dk = keys[j] - keys[i]
    ramp = (j > i) & (dk > 1e-30)
    slope = np.where(ramp[:, None], (cols[j] - cols[i]) / np.where(ramp, dk, 1.0)[:, None], 0.0)
    A0 = cols[i] - slope * keys[i][:, None]
    return A0, slope


class _Medium:
    """Sub-segments with linear RGBA in density, ready for the quadrature."""

    def __init__(self, seg, tf, reference_distance):
        keys = [r[0] for r in tf.rows]
        self.seg = seg.split(keys)
        s = self.seg
        mid = np.clip(_horner(s.coef, np.full(len(s.coef), 0.5)), 0.0, 1.0)
        self.A0, self.A1 = _tf_linear(tf, mid)
        dmin, dmax, _ = s.extrema()
        a_lo = self.A0[:, 3] + self.A1[:, 3] * dmin
        a_hi = self.A0[:, 3] + self.A1[:, 3] * dmax
        self.a_max = np.maximum(a_lo, a_hi)
        self.opaque = np.minimum(a_lo, a_hi) >= 1.0
        self.ref = float(reference_distance)

    def nodes(self, p, x0, x1, xi):
        """sigma and rgb at local points x0 + (x1 - x0) * xi of sub-segments p: (P, k)."""
        s = x0[:, None] + (x1 - x0)[:, None] * xi[None, :]
        d = np.clip(_horner(self.seg.coef[p], s), 0.0, 1.0)
        A0, A1 = self.A0[p], self.A1[p]
        alpha = np.clip(A0[:, None, 3] + A1[:, None, 3] * d, 0.0, 1.0 - 2.0 ** -53)
        sigma = -np.log1p(-alpha) / self.ref
        rgb = np.clip(A0[:, None, :3] + A1[:, None, :3] * d[..., None], 0.0, 1.0)
        return sigma, rgb

    def panel(self, p, x0, x1):
        """(tau, C (P, 3)) of panels [x0, x1] of sub-segments p, T = 1 at the panel start."""
        sigma, rgb = self.nodes(p, x0, x1, _XI)
        L = (self.seg.tb - self.seg.ta)[p] * (x1 - x0)
        tau_nodes = L[:, None] * (sigma @ _S.T)
        tau = L * (sigma @ _W)
        w = (_W[None, :] * np.exp(-tau_nodes) * sigma)[..., None] * rgb
        return tau, L[:, None] * w.sum(axis=1)

    def depth(self, p, x0, x1):
        """Optical depth over [x0, x1] of sub-segments p."""
        sigma, _ = self.nodes(p, x0, x1, _XI)
        return (self.seg.tb - self.seg.ta)[p] * (x1 - x0) * (sigma @ _W)

    def refined(self, p, x0, x1):
        """:meth:`panel` on both halves, combined, and the difference to the whole panel."""
        xm = 0.5 * (x0 + x1)
        P = len(p)
        tau, C = self.panel(np.concatenate([p, p, p]), np.concatenate([x0, x0, xm]),
                            np.concatenate([x1, xm, x1]))
        tw, tl, tr = tau[:P], tau[P:2 * P], tau[2 * P:]
        Cw, Cl, Cr = C[:P], C[P:2 * P], C[2 * P:]
        th = tl + tr
        Ch = Cl + np.exp(-tl)[:, None] * Cr
        err = np.maximum(np.abs(Cw - Ch).max(axis=1), np.abs(np.exp(-tw) - np.exp(-th)))
        return th, Ch, err


def _integrate(med, tol):
    """Adaptive panels over all sub-segments with a > 0: (sub, x0, x1, tau, C)."""
    seg = med.seg
    active = np.flatnonzero((med.a_max > 0.0) & ~med.opaque)
    chord = (seg.t_out - seg.t_in)[seg.ray]
    queue = [(active, np.zeros(active.size), np.ones(active.size), np.zeros(active.size, int))]
    out = []
    while queue:
        p, x0, x1, depth = queue.pop()
        if p.size > _PANEL_CHUNK:
            h = _PANEL_CHUNK
            queue.append((p[h:], x0[h:], x1[h:], depth[h:]))
            p, x0, x1, depth = p[:h], x0[:h], x1[:h], depth[:h]
        if not p.size:
            continue
        tau, C, err = med.refined(p, x0, x1)
        L = (seg.tb - seg.ta)[p] * (x1 - x0)
        ok = (err <= np.maximum(tol * L / chord[p], 1e-3 * tol)) | (depth >= 50)
        out.append((p[ok], x0[ok], x1[ok], tau[ok], C[ok]))
        bad = ~ok
        if bad.any():
            pb, a, b, db = p[bad], x0[bad], x1[bad], depth[bad] + 1
            m = 0.5 * (a + b)
            queue.append((np.concatenate([pb, pb]), np.concatenate([a, m]),
                          np.concatenate([m, b]), np.concatenate([db, db])))
    op = np.flatnonzero(med.opaque)
    if op.size:
        # a = 1 on the whole sub-segment: opaque at its start, with the colour there
        A0, A1 = med.A0[op], med.A1[op]
        d0 = np.clip(seg.coef[op, 0], 0.0, 1.0)
        rgb = np.clip(A0[:, :3] + A1[:, :3] * d0[:, None], 0.0, 1.0)
        out.append((op, np.zeros(op.size), np.ones(op.size), np.full(op.size, np.inf), rgb))
    if not out:
        e = np.zeros(0)
        return np.zeros(0, np.intp), e, e, e, np.zeros((0, 3))
    cols = [np.concatenate([o[k] for o in out]) for k in range(4)]
    C = np.concatenate([o[4] for o in out]).reshape(-1, 3)
    return (*cols, C)


def _accumulate(seg, tf, settings, tol=1e-7):
    """Per ray: C (R, 3), O (R,), termination t (R,) (nan: none)."""
    R = seg.n_rays
    C_out = np.zeros((R, 3))
    O_out = np.zeros(R)
    t_end = np.full(R, np.nan)
    med = _Medium(seg, tf, settings.reference_distance)
    p, x0, x1, tau, C = _integrate(med, tol)
    if not p.size:
        return C_out, O_out, t_end
    order = _group_order(p, x0)
    p, x0, x1, tau, C = p[order], x0[order], x1[order], tau[order], C[order]
    ray = med.seg.ray[p]
    starts = _group_starts(ray, R)
    col = np.arange(len(p)) - starts[ray]
    width = int(col.max()) + 1
    TAU = np.zeros((R, width))
    TAU[ray, col] = tau
    before = np.zeros((R, width))
    np.cumsum(TAU[:, :-1], axis=1, out=before[:, 1:])
    cutoff = float(settings.opacity_cutoff)
    tau_cut = np.inf if cutoff >= 1.0 else -np.log1p(-cutoff)
    tb_ = before[ray, col]
    term = np.isinf(tau) | (tb_ + tau >= tau_cut)
    first = np.full(R, len(p))
    np.minimum.at(first, ray[term], np.flatnonzero(term))
    counted = np.flatnonzero(np.arange(len(p)) < first[ray])
    weight = np.exp(-tb_[counted])
    np.add.at(C_out, ray[counted], weight[:, None] * C[counted])
    total = before[:, -1] + TAU[:, -1]
    O_out = -np.expm1(-total)
    tr = np.flatnonzero(first < len(p))
    if tr.size:
        j = first[tr]
        T0 = np.exp(-tb_[j])
        opaque = np.isinf(tau[j])
        # the ray becomes opaque: the rest of its light comes from that point
        oq = np.flatnonzero(opaque)
        C_out[tr[oq]] += T0[oq, None] * C[j[oq]]
        O_out[tr[oq]] = 1.0
        sub = med.seg
        t_end[tr[oq]] = sub.ta[p[j[oq]]] + x0[j[oq]] * (sub.tb - sub.ta)[p[j[oq]]]
        ok = np.flatnonzero(~opaque)
        if ok.size:
            jj = j[ok]
            target = tau_cut - tb_[jj]
            lo, hi = x0[jj].copy(), x1[jj].copy()
            pp, a0 = p[jj], x0[jj]
            for _ in range(_BISECT_STEPS):
                m = 0.5 * (lo + hi)
                up = med.depth(pp, a0, m) >= target
                hi = np.where(up, m, hi)
                lo = np.where(up, lo, m)
            xs = 0.5 * (lo + hi)
            _, Cp, _ = med.refined(pp, a0, xs)
            C_out[tr[ok]] += T0[ok, None] * Cp
            O_out[tr[ok]] = cutoff
            t_end[tr[ok]] = sub.ta[pp] + xs * (sub.tb - sub.ta)[pp]
    return C_out, O_out, t_end


def exact_accumulate(volume, tf, origin, direction, settings=None):
    """The emission-absorption integral that accumulate with opacity correction converges to.

    With ``sigma(t) = -ln(1 - a(d(t))) / reference_distance`` and emission ``rgb(d(t))``:
    ``C = int T sigma rgb dt``, ``T(t) = exp(-int_0^t sigma)``, ``O = 1 - T(end)``, the
    integrals stopping where ``O`` reaches ``settings.opacity_cutoff`` (the core includes
    the sample that reaches it, whose weight vanishes as the step shrinks). To 1e-6.
    ``settings.opacity_correction`` is ignored: without correction there is no limit.

    Returns
    -------
    Accumulated
        ``(color (3,), opacity, termination_t)``, before the background.
    """
    settings = settings or Settings()
    seg = ray_segments(volume, origin, direction)
    C, O, t = _accumulate(seg, tf, settings)
    return Accumulated(C[0], float(O[0]), None if np.isnan(t[0]) else float(t[0]))


# -- whole images -----------------------------------------------------------------------------
def reference_rays(volume, tf, origins, directions, settings=None):
    """Reference RGBA of many rays (float64, shape (R, 4)), after the background.

    As :func:`raycast_core.render.render_rays`: the pixel is C + (1 - O) * background with
    alpha O; a ray that misses the box is the background. For accumulate the reference is
    the opacity-corrected limit (whatever ``opacity_correction`` says).
    """
    settings = settings or Settings()
    o = np.atleast_2d(np.asarray(origins, np.float64))
    d = np.atleast_2d(np.asarray(directions, np.float64))
    o, d = np.broadcast_arrays(o, d)
    out = np.zeros((len(o), 4))
    for i in range(0, len(o), _RAY_CHUNK):
        out[i:i + _RAY_CHUNK] = _reference_chunk(volume, tf, o[i:i + _RAY_CHUNK],
                                                 d[i:i + _RAY_CHUNK], settings)
    return out


def _premultiplied(tf, densities):
    A0, A1 = _tf_linear(tf, np.atleast_1d(np.asarray(densities, np.float64)))
    rgba = np.clip(A0 + A1 * np.atleast_1d(densities)[:, None], 0.0, 1.0)
    rgba[:, :3] *= rgba[:, 3:4]
    return rgba


def _reference_chunk(volume, tf, o, d, settings):
    seg = ray_segments(volume, o, d)
    R = seg.n_rays
    method = settings.method
    if method == "accumulate":
        C, O, _ = _accumulate(seg, tf, settings)
    else:
        if method == "maximum":
            dens, _ = _maxima(seg)
            rgba = _premultiplied(tf, dens)
        elif method == "average":
            rgba = _premultiplied(tf, _averages(seg))
        else:
            _, found = _firsts(seg, settings.density_matching_value)
            hit_c = _premultiplied(tf, [settings.density_matching_value])[0]
            miss_c = _premultiplied(tf, [0.0])[0]
            rgba = np.where(found[:, None], hit_c, miss_c)
        rgba[~seg.hit] = 0.0
        C, O = rgba[:, :3], rgba[:, 3]
    bg = np.asarray(settings.background, np.float64)
    return np.column_stack([C + (1.0 - O)[:, None] * bg, O])


def reference_render(volume, tf, camera, settings=None):
    """The reference image of :func:`raycast_core.render`: float64, shape (H, W, 4).

    Same rays (``camera.pixel_rays``), background and supersampling (the s x s sub-rays'
    RGBA averaged) as the core; each ray's colour is the method's exact answer.
    """
    settings = settings or Settings()
    s = settings.supersampling
    o, d = camera.pixel_rays(s)
    rgba = reference_rays(volume, tf, o.reshape(-1, 3), d.reshape(-1, 3), settings)
    rgba = rgba.reshape(camera.height, camera.width, s * s, 4)
    return rgba.mean(axis=2)
