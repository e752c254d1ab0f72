"""Pre-integrated transfer functions (Engel, Kraus and Ertl 2001) for accumulate.

A segment of length L whose density runs linearly from ``d_f`` (front) to ``d_b`` (back)
has, in the emission-absorption model that accumulate with opacity correction converges to
(``sigma(d) = -ln(1 - a(d)) / reference_distance``, emission ``rgb(d)``):

- optical depth ``tau = int_0^L sigma(d(x)) dx`` and opacity ``o = 1 - exp(-tau)``;
- premultiplied colour ``E = int_0^L exp(-int_0^x sigma) sigma(d(x)) rgb(d(x)) dx``.

Both depend only on (d_f, d_b) once L is fixed, so they are tabulated on a grid of
:data:`TABLE_SIZE` x :data:`TABLE_SIZE` density pairs (densities i / (TABLE_SIZE - 1))
for L = sample_distance, and looked up with bilinear interpolation of ``tau`` and ``E``.
A table is built per (transfer function, sample_distance, reference_distance) and cached
(:func:`table_for`). A segment of another length (a ray's shorter last segment) is
integrated directly by the same quadrature.

The quadrature cuts each segment into :data:`SUBSTEPS` equal sub-segments, each with the
density, opacity and colour at its midpoint, composited exactly (float64); opacity 1 makes
a sub-segment opaque. Where the table's alpha is 0 on the whole density interval of a
segment, its entries are exactly 0 (so empty-space skipping changes nothing).

>>> from raycast_core.transfer import TransferFunction
>>> tf = TransferFunction([(0.0, (1, 0, 0, 0.5))])          # a constant medium
>>> t = table_for(tf, 0.1, 0.1)                              # L = reference distance
>>> E, o, tau = t.segments(np.float32([0.3]), np.float32([0.7]), np.float32([0.1]))
>>> round(float(o[0]), 6), round(float(E[0][0]), 6)          # o = a, E = a * rgb
(0.5, 0.5)
"""

import threading
from collections import OrderedDict

import numpy as np

__all__ = ["TABLE_SIZE", "SUBSTEPS", "PreintegrationTable", "table_for", "segment_integrals"]

#: Density grid points per axis of a table (uint8 densities k / 255 fall on grid points).
TABLE_SIZE = 256
#: Sub-segments of the quadrature of one segment.
SUBSTEPS = 32
# optical depth standing for opaque (as in compositing)
_TAU_MAX = 80.0
_CACHE_SIZE = 8
_cache = OrderedDict()
_lock = threading.Lock()


def _tf64(tf):
    keys = np.array([r[0] for r in tf.rows], np.float64)
    cols = np.array([r[1] for r in tf.rows], np.float64)
    return keys, cols


def _rgba64(keys, cols, d):
    """The table's RGBA at densities ``d`` (any shape), float64, the design's edge rules."""
    K = len(keys)
    i = np.clip(np.searchsorted(keys, d, side="right") - 1, 0, K - 1)
    j = np.minimum(i + 1, K - 1)
    dk = keys[j] - keys[i]
    ramp = dk > 1e-30
    w = np.where(ramp, (d - keys[i]) / np.where(ramp, dk, 1.0), 0.0)
    w = np.clip(w, 0.0, 1.0)[..., None]
    return cols[i] + w * (cols[j] - cols[i])


def segment_integrals(tf, front, back, length, reference_distance, substeps=SUBSTEPS):
    """Premultiplied colour ``E`` (K, 3) and optical depth ``tau`` (K,) of segments.

    Parameters
    ----------
    tf : TransferFunction
    front, back, length : array_like, shape (K,)
        Front and back densities and lengths of K segments (the density is linear along each).
    reference_distance : float

    Returns
    -------
    E : ndarray float64 (K, 3)
    tau : ndarray float64 (K,), possibly inf (an opaque segment)
    """
    keys, cols = _tf64(tf)
    f = np.asarray(front, np.float64).reshape(-1)
    b = np.asarray(back, np.float64).reshape(-1)
    L = np.broadcast_to(np.asarray(length, np.float64), f.shape).reshape(-1)
    K = f.size
    E = np.zeros((K, 3))
    tau = np.zeros(K)
    x = (np.arange(substeps) + 0.5) / substeps
    chunk = max(1, (1 << 20) // substeps)
    for s in range(0, K, chunk):
        sl = slice(s, s + chunk)
        d = f[sl, None] + (b[sl] - f[sl])[:, None] * x[None, :]
        rgba = _rgba64(keys, cols, np.clip(d, 0.0, 1.0))
        a = rgba[..., 3]
        with np.errstate(divide="ignore"):
            t = -np.log1p(-np.minimum(a, 1.0)) * (L[sl] / (substeps * reference_distance))[:, None]
        o = -np.expm1(-t)
        before = np.zeros_like(t)
        np.cumsum(t[:, :-1], axis=1, out=before[:, 1:])
        T = np.exp(-before)
        E[sl] = np.einsum("km,kmc->kc", T * o, rgba[..., :3])
        tau[sl] = before[:, -1] + t[:, -1]
    return E, tau


class PreintegrationTable:
    """The pre-integrated colour and optical depth of segments of one length.

    Attributes
    ----------
    tf : TransferFunction
    length, reference_distance : float
    tau : ndarray float32 (N, N)
        Optical depth of a segment from density i / (N - 1) to j / (N - 1), clamped at 80.
    E : ndarray float32 (N, N, 3)
        Its premultiplied colour.
    """

    def __init__(self, tf, length, reference_distance, size=TABLE_SIZE, substeps=SUBSTEPS):
        self.tf = tf
        self.length = float(length)
        self.reference_distance = float(reference_distance)
        self.size = int(size)
        self.substeps = int(substeps)
        g = np.linspace(0.0, 1.0, self.size)
        fi, bi = np.meshgrid(g, g, indexing="ij")
        E, tau = segment_integrals(tf, fi.ravel(), bi.ravel(), self.length,
                                   self.reference_distance, self.substeps)
        self.tau = np.minimum(tau, _TAU_MAX).astype(np.float32).reshape(self.size, self.size)
        self.E = E.astype(np.float32).reshape(self.size, self.size, 3)
        # one flat (N * N, 4) array: a lookup gathers the four values of an entry at once
        self._flat = np.ascontiguousarray(
            np.concatenate([self.E, self.tau[..., None]], axis=-1).reshape(-1, 4))
        self._length32 = np.float32(self.length)

    def lookup(self, front, back):
        """Bilinear lookup: (E (3 arrays), tau) for densities ``front``, ``back`` (float32)."""
        n1 = np.float32(self.size - 1)
        shape = np.shape(front)
        idx, w = [], []
        for v in (front, back):
            p = np.asarray(v, np.float32).reshape(-1) * n1
            np.clip(p, 0.0, n1, out=p)
            i0 = np.minimum(p.astype(np.intp), self.size - 2)
            p -= i0
            idx.append(i0)
            w.append(p[:, None])
        base = idx[0] * self.size + idx[1]
        t = self._flat
        v00 = t.take(base, axis=0)
        v01 = t.take(base + 1, axis=0)
        v10 = t.take(base + self.size, axis=0)
        v11 = t.take(base + self.size + 1, axis=0)
        wf, wb = w
        v0 = v00 + wb * (v01 - v00)
        v1 = v10 + wb * (v11 - v10)
        v = v0 + wf * (v1 - v0)
        return [v[:, c].reshape(shape) for c in range(3)], v[:, 3].reshape(shape)

    def segments(self, front, back, lengths):
        """Premultiplied colour (3 arrays), opacity and optical depth of segments, float32.

        Segments of the table's length are looked up; others are integrated directly.
        """
        front = np.asarray(front, np.float32)
        back = np.asarray(back, np.float32)
        lengths = np.asarray(lengths, np.float32)
        E, tau = self.lookup(front, back)
        other = np.flatnonzero((lengths != self._length32).reshape(-1))
        if other.size:
            Ed, td = segment_integrals(self.tf, front.reshape(-1)[other],
                                       back.reshape(-1)[other], lengths.reshape(-1)[other],
                                       self.reference_distance, self.substeps)
            tau.reshape(-1)[other] = np.minimum(td, _TAU_MAX)
            for c in range(3):
                E[c].reshape(-1)[other] = Ed[:, c]
        tau = np.maximum(tau, 0.0)
        a = -np.expm1(-tau)
        return E, a.astype(np.float32), tau.astype(np.float32)

    def clear_index_runs(self):
        """Grid index intervals on which the table's alpha is 0: list of (first, last)."""
        g = np.linspace(0.0, 1.0, self.size).astype(np.float32)
        zero_at = self.tf.max_opacity_between(g, g) <= 0
        zero_between = self.tf.max_opacity_between(g[:-1], g[1:]) <= 0
        runs, start = [], None
        for i in range(self.size):
            if start is None:
                if zero_at[i]:
                    start = i
            elif not zero_between[i - 1]:
                runs.append((start, i - 1))
                start = i if zero_at[i] else None
        if start is not None:
            runs.append((start, self.size - 1))
        return runs


def table_for(tf, sample_distance, reference_distance):
    """The (cached) table of ``tf`` for segments of ``sample_distance``."""
    key = (tuple(tf.rows), float(np.float32(sample_distance)), float(reference_distance))
    with _lock:
        t = _cache.get(key)
        if t is not None:
            _cache.move_to_end(key)
            return t
    t = PreintegrationTable(tf, float(np.float32(sample_distance)), reference_distance)
    with _lock:
        _cache[key] = t
        while len(_cache) > _CACHE_SIZE:
            _cache.popitem(last=False)
    return t
