"""Front-to-back compositing: accumulate, average, maximum and first.

Each method is a small state machine over blocks of samples of many rays at once, shape
(B, R): consecutive samples by rays (sample-major, so that one sample of every ray is a
contiguous row). The whole-image renderer and the per-ray records run the same code, so they
agree sample by sample.

Accumulate carries the transmittance ``T = (1 - o_1) ... (1 - o_n)`` and the colour in float64,
multiplied sample after sample in order, with each opacity o_n in float64: 10^4 or more samples
per ray stay within 1e-6 of an exact computation (a float32 product of 1 - o_n drifts by 1e-4
there, as each factor near 1 rounds the same way). The compiled kernels (``_numba``) do the
same operations in the same order, so their transmittance, and with it the sample at which
a ray reaches the opacity cutoff, is the same to the last bit, not just to rounding.
"""

import copy
from dataclasses import dataclass
from typing import Optional

import numpy as np

from .sampling import _constant
from .settings import Settings

__all__ = ["composite", "Composite", "FORMULAS", "LEGEND"]

# an opacity this close below the cutoff counts as reaching it (float32 rounding of O)
_CUTOFF_TOLERANCE = 2e-7


class _Method:
    """State of one compositing method for R rays."""

    terminates = False
    per_ray = ()  # names of the per-ray state arrays
    #: rows of densities a block carries before its first sample (pre-integration: 1)
    lead = 0

    def __init__(self, n_rays, settings, tf):
        self.settings = settings
        self.tf = tf

    def compact(self, keep):
        """Keep the state of rays ``keep`` (an index or mask array)."""
        for name in self.per_ray:
            setattr(self, name, getattr(self, name)[keep])

    def step_rows(self, rows, d, lengths, valid, record):
        """:meth:`step` for some rays only (``rows``: index array or ``slice(None)``);
        the state of the others is untouched."""
        if isinstance(rows, slice):
            return self.step(d, lengths, valid, record)
        sub = copy.copy(self)
        sub.compact(rows)
        j, rec = sub.step(d, lengths, valid, record)
        for name in self.per_ray:
            getattr(self, name)[rows] = getattr(sub, name)
        return j, rec


def cutoff_threshold(settings):
    """The opacity O at or above which a ray has reached the opacity cutoff X."""
    return float(np.float32(settings.opacity_cutoff - _CUTOFF_TOLERANCE))


class _Accumulate(_Method):
    terminates = True
    per_ray = ("C", "T")

    def __init__(self, n_rays, settings, tf):
        super().__init__(n_rays, settings, tf)
        self.C = np.zeros((n_rays, 3), np.float64)
        self.T = np.ones(n_rays, np.float64)  # transmittance, O = 1 - T

    #: samples() gives the colours c (emission o c) rather than the emission itself
    emits_colours = True

    def samples(self, d, lengths, valid):
        """Per sample: the table's (r, g, b, alpha) (float32), the opacity o after opacity
        correction (float64) and what it emits: the colours (r, g, b), o times which is the
        emission (:attr:`emits_colours`); all (B, R)."""
        tf = self.tf
        lo, w = tf._interval_weights(d)
        r, g, b, alpha = [tf._channel(c, lo, w) for c in range(4)]
        alpha *= valid
        o = corrected_opacity(tf, alpha, lo, w, lengths, self.settings)
        return (r, g, b, alpha), o, (r, g, b)

    def step(self, d, lengths, valid, record):
        table, a, emission = self.samples(d, lengths, valid)
        B, R = a.shape
        # (B + 1, R): the transmittance before sample 1 .. after sample B, one product at a
        # time (cumprod along the samples is sequential: T_n = T_(n-1) * (1 - o_n))
        trans = np.empty((B + 1, R), np.float64)
        trans[0] = self.T
        np.subtract(1.0, a, out=trans[1:])
        np.cumprod(trans, axis=0, out=trans)
        before, after = trans[:-1], trans[1:]
        reached = (1.0 - after) >= cutoff_threshold(self.settings)
        reached &= valid
        j = _first_true(reached)
        done = j >= 0
        if done.any():
            # samples after the one that reaches the cutoff add nothing
            cut = np.arange(B)[:, None] > np.where(done, j, B)[None, :]
            before = np.where(cut, 0.0, before).astype(before.dtype, copy=False)
        rec = None
        if self.emits_colours:
            before = before * a     # the weight of each colour
        if record:
            contrib = np.stack([before * e for e in emission], axis=-1)    # (B, R, 3)
            C = np.cumsum(contrib, axis=0) + self.C[None]
            O = 1.0 - after   # frozen after T by finish_record
            rec = dict(colors=np.stack(table, axis=-1), opacities=a,
                       composited_colors=C.astype(np.float32),
                       composited_opacities=O.astype(np.float32))
            self.C = C[-1]
        else:
            self.C = self.C + np.stack([np.einsum("br,br->r", before, e) for e in emission],
                                       axis=-1)
        last = np.where(done, j + 1, B)
        self.T = trans[last, np.arange(R)]
        return j, rec

    def final(self):
        return self.C.astype(np.float32), (1.0 - self.T).astype(np.float32)


class _Preintegrated(_Accumulate):
    """Accumulate over pre-integrated segments: a block's densities have one leading row,
    the front density of its first segment; segment n runs from row n to row n + 1."""

    lead = 1

    def __init__(self, n_rays, settings, tf):
        super().__init__(n_rays, settings, tf)
        from .preintegration import table_for
        self.table = table_for(tf, settings.sample_distance, settings.reference_distance)

    def samples(self, d, lengths, valid):
        front, back = d[:-1], d[1:]
        E, _, tau = self.table.segments(front, back, lengths)
        for e in E:
            e *= valid
        o = -np.expm1(-(tau * valid).astype(np.float64))   # as _numba._march
        a = o.astype(np.float32)
        # the segment's colour (E / o): what the row's c shows, so that o c = E
        with np.errstate(divide="ignore", invalid="ignore"):
            c = [np.where(a > 0, e / a, 0.0).astype(np.float32) for e in E]
        return (c[0], c[1], c[2], a), o, E

    emits_colours = False


# -- opacity correction -------------------------------------------------------------------------
# per-sample bound on the error of the tabulated opacity: 1e4 samples stay within 1e-5
_TABLE_ERROR = 1e-9
_TABLE_STEPS = (1024, 4096, 16384, 65536)
_tables = {}


def corrected_opacity(tf, alpha, lo, w, lengths, settings):
    """Opacity ``1 - (1 - alpha) ** (l / reference_distance)`` of each sample, float64.

    ``alpha``, ``w`` (float32) and ``lo`` are the table's alpha, weight and interval per
    sample (:meth:`TransferFunction._interval_weights`), ``lengths`` (float32) the length each
    sample stands for. Samples of the full sample distance (alpha < 1) interpolate the
    :func:`opacity_table` (within 1e-9 of the formula and much faster); others evaluate the
    formula in float64. Zero alpha gives exactly 0. The compiled kernel does the same.
    """
    if not settings.opacity_correction:
        return alpha.astype(np.float64)
    sd = np.float32(settings.sample_distance)
    ref = np.float32(settings.reference_distance)
    table = opacity_table(tf, sd, ref)
    M = table.shape[1] - 1
    if M > 0:
        # one gather per sample: (value, step to the next grid point) as a complex number
        pairs = _opacity_pairs(table)
        g = w * np.float32(M)
        fl = np.floor(g)        # (float floor and clamp: faster than int and back)
        np.minimum(fl, _constant(M - 1, fl), out=fl)
        gf = g - fl
        gi = fl.astype(np.intp)
        t0 = lo * M
        t0 += gi
        v = pairs.take(t0, mode="wrap")   # in range by construction; faster than "raise"
        o = v.imag * gf
        o += v.real
        # (a table exists only where alpha stays below 1)
        direct = np.flatnonzero((lengths != sd).ravel())
    else:
        o = np.empty(alpha.shape)
        direct = np.arange(alpha.size)
    if direct.size:
        a = alpha.ravel()[direct].astype(np.float64)
        ratio = (lengths.ravel()[direct] / ref).astype(np.float64)
        with np.errstate(divide="ignore"):
            lr = np.log1p(-a)       # -inf at alpha = 1: o = 1 (invalid samples: 0 * 0)
        lr *= ratio
        np.nan_to_num(lr, copy=False, nan=0.0)
        o.ravel()[direct] = -np.expm1(lr)
    # zero alpha gives exactly 0 from the table too: alpha is linear inside an interval and
    # never negative, so it is 0 only at a grid point of alpha 0 (w = 0, or w = 1 where the
    # interpolation is o0 + (0 - o0)) or on an interval of alpha 0 (a column of zeros)
    return o




def _opacity_pairs(table):
    """(K * M,) complex128: grid value + 1j * (next grid value - it) of each table step."""
    key = ("pairs", id(table))
    pairs = _tables.get(key)
    if pairs is None or pairs[0] is not table:
        v = table[:, :-1] + 1j * (table[:, 1:] - table[:, :-1])
        pairs = _tables[key] = (table, np.ascontiguousarray(v).ravel())
    return pairs[1]


def opacity_table(tf, sd, reference_distance):
    """Corrected opacity ``1 - (1 - a) ** (sd / reference_distance)`` of full-length segments
    on a grid of M + 1 weights across each table interval: ``(K, M + 1)`` float64 (row q:
    interval q), where linear interpolation between grid points is within ``_TABLE_ERROR``
    of the exact value (alpha is linear in the weight inside an interval, so the corrected
    opacity is smooth there: the error is at most h^2 / 8 max |g''|). Empty ``(0, 1)`` when
    no grid of ``_TABLE_STEPS`` is fine enough (alpha near 1 with a ratio below 2): then each
    opacity is computed (see :func:`corrected_opacity`)."""
    key = (tuple(tf.rows), float(np.float32(sd)), float(np.float32(reference_distance)))
    table = _tables.get(key)
    if table is not None:
        return table
    r32 = np.float32(sd) / np.float32(reference_distance)
    r = float(r32)
    a0 = tf.colors[:, 3].astype(np.float64)
    da = np.array(tf._delta[3], np.float64)
    a_max = np.maximum(a0, a0 + da)
    if np.any(a_max >= 1.0 - 1e-6):    # (so float32 rounding never brings alpha to 1)
        curv = np.inf
    else:
        curv = float(np.max(da ** 2 * r * abs(1.0 - r) * (1.0 - a_max) ** min(r - 2.0, 0.0)))
    table = np.zeros((0, 1))
    for M in _TABLE_STEPS:
        if curv / (8.0 * M * M) <= _TABLE_ERROR:
            w = (np.arange(M + 1, dtype=np.float64) / M).astype(np.float32)
            alpha = tf._delta[3][None, :] * w[:, None] + tf._base[3][None, :]   # float32
            alpha = np.minimum(alpha.astype(np.float64), 1.0)
            with np.errstate(divide="ignore"):
                table = -np.expm1(r * np.log1p(-alpha))
            table = np.ascontiguousarray(table.T)
            break
    if len(_tables) > 16:
        _tables.clear()
    _tables[key] = table
    return table


class _Average(_Method):
    """The mean density so far, each sample weighted by the length it stands for.

    All segments but a ray's last are ``sample_distance`` long, so this is the
    plain mean of d_1..d_n except that the short last segment counts for its
    length: the mean along the chord then converges at second order.
    """

    per_ray = ("total", "length")

    def __init__(self, n_rays, settings, tf):
        super().__init__(n_rays, settings, tf)
        self.total = np.zeros(n_rays, np.float64)
        self.length = np.zeros(n_rays, np.float64)

    def step(self, d, lengths, valid, record):
        w = np.where(valid, lengths, np.float32(0.0)).astype(np.float64)
        wd = w * d
        rec = None
        if record:
            running = np.cumsum(wd, axis=0) + self.total[None, :]
            covered = np.cumsum(w, axis=0) + self.length[None, :]
            mean = (running / np.where(covered > 0, covered, 1.0)).astype(np.float32)
            rec = _premultiplied_record(self.tf, d, mean)
        self.total = self.total + wd.sum(axis=0)
        self.length = self.length + w.sum(axis=0)
        return np.full(d.shape[1], -1), rec

    def value(self):
        return (self.total / np.where(self.length > 0, self.length, 1.0)).astype(np.float32)

    def final(self):
        c = self.tf.premultiplied(self.value())
        return c[:, :3], c[:, 3]


class _Maximum(_Method):
    per_ray = ("peak",)

    def __init__(self, n_rays, settings, tf):
        super().__init__(n_rays, settings, tf)
        self.peak = np.zeros(n_rays, np.float32)

    def step(self, d, lengths, valid, record):
        dv = np.where(valid, d, np.float32(0.0))
        rec = None
        if record:
            running = np.maximum.accumulate(dv, axis=0)
            np.maximum(running, self.peak[None, :], out=running)
            rec = _premultiplied_record(self.tf, d, running)
            rec["running_maximum"] = running
        self.peak = np.maximum(self.peak, dv.max(axis=0))
        return np.full(d.shape[1], -1), rec

    def value(self):
        return self.peak

    def final(self):
        c = self.tf.premultiplied(self.peak)
        return c[:, :3], c[:, 3]


class _First(_Method):
    terminates = True
    per_ray = ("found",)

    def __init__(self, n_rays, settings, tf):
        super().__init__(n_rays, settings, tf)
        self.found = np.zeros(n_rays, bool)
        Y = settings.density_matching_value
        self.miss_color = tf.premultiplied(np.float32(0.0))
        self.match_color = tf.premultiplied(np.float32(Y))

    def step(self, d, lengths, valid, record):
        # the first sample at or above Y: the value was crossed between it and the previous one
        match = valid & (d >= np.float32(self.settings.density_matching_value))
        j = _first_true(match)
        rec = None
        if record:
            after = np.cumsum(match, axis=0) > 0
            after |= self.found[None, :]
            c = np.where(after[..., None], self.match_color, self.miss_color).astype(np.float32)
            rgba = self.tf(d)
            rec = dict(colors=rgba, opacities=rgba[..., 3],
                       composited_colors=c[..., :3], composited_opacities=c[..., 3])
        self.found = self.found | (j >= 0)
        return j, rec

    def final(self):
        c = np.where(self.found[:, None], self.match_color, self.miss_color).astype(np.float32)
        return c[:, :3], c[:, 3]


def _premultiplied_record(tf, d, running_density):
    c = tf.premultiplied(running_density)
    rgba = tf(d)
    return dict(colors=rgba, opacities=rgba[..., 3],
                composited_colors=c[..., :3], composited_opacities=c[..., 3])


def _first_true(mask):
    """Index of the first True along axis 0 (samples), per ray; -1 where none."""
    if mask.shape[0] == 0:
        return np.full(mask.shape[1], -1)
    j = mask.argmax(axis=0)
    return np.where(mask[j, np.arange(mask.shape[1])], j, -1)


METHOD_CLASSES = {"accumulate": _Accumulate, "average": _Average,
                  "maximum": _Maximum, "first": _First}


def method_state(n_rays, settings, tf):
    """A fresh compositing state for ``n_rays`` rays."""
    if settings.preintegrating:
        return _Preintegrated(n_rays, settings, tf)
    return METHOD_CLASSES[settings.method](n_rays, settings, tf)


@dataclass
class Composite:
    """The result of compositing one ray's samples (see :func:`composite`).

    Attributes
    ----------
    densities : ndarray, shape (N,)
    colors : ndarray, shape (N, 4)
        Each sample's RGBA from the transfer function.
    opacities : ndarray, shape (N,)
        Each sample's opacity (after opacity correction, for accumulate).
    composited_colors : ndarray, shape (N, 3)
        C_n, premultiplied.
    composited_opacities : ndarray, shape (N,)
        O_n.
    termination_index : int or None
        0-based index of the sample at which T became true.
    color : ndarray, shape (4,)
        (C, O) of the whole ray, before the background.
    """

    densities: np.ndarray
    colors: np.ndarray
    opacities: np.ndarray
    composited_colors: np.ndarray
    composited_opacities: np.ndarray
    termination_index: Optional[int]
    color: np.ndarray


def composite(densities, transfer_function, settings=None, segment_lengths=None):
    """Composite one ray's sample densities front to back.

    Parameters
    ----------
    densities : array_like, shape (N,)
        Sample densities in order along the ray.
    transfer_function : TransferFunction
    settings : Settings, optional
    segment_lengths : array_like, shape (N,), optional
        Length each sample stands for; default ``settings.sample_distance``.

    With ``settings.preintegrated`` (accumulate), ``densities`` are the N + 1 densities at
    the ends of N segments (the first is the entry point's) and the result has N rows, one
    per segment; ``segment_lengths`` has N values.

    Returns
    -------
    Composite
        With early ray termination on, the arrays end at the terminating
        sample; off, they hold every sample, frozen after T.

    Examples
    --------
    >>> from raycast_core.transfer import TransferFunction
    >>> tf = TransferFunction([(0, (1, 0, 0, 0.5)), (1, (1, 0, 0, 0.5))])
    >>> s = Settings(opacity_correction=False, opacity_cutoff=0.7)
    >>> r = composite([0.2, 0.4, 0.6], tf, s)
    >>> r.composited_opacities.tolist(), r.termination_index
    ([0.5, 0.75, 0.75], 1)
    """
    settings = settings or Settings()
    state = method_state(1, settings, transfer_function)
    d = np.asarray(densities, dtype=np.float32).reshape(-1, 1)
    n = d.shape[0] - state.lead
    if n < 0:
        raise ValueError("pre-integration needs at least one density (the entry point's)")
    if segment_lengths is None:
        lengths = np.full((n, 1), settings.sample_distance, np.float32)
    else:
        lengths = np.asarray(segment_lengths, dtype=np.float32).reshape(-1, 1)
        if lengths.shape[0] != n:
            raise ValueError(f"segment_lengths has {lengths.shape[0]} values for {n} "
                             f"{'segments' if state.lead else 'densities'}")
        if np.any(~np.isfinite(lengths)) or np.any(lengths <= 0):
            raise ValueError("segment_lengths must be finite and > 0")
    j, rec = state.step(d, lengths, np.ones((n, 1), bool), record=True)
    return finish_record(d[state.lead:, 0], {k: v[:, 0] for k, v in rec.items()},
                         int(j[0]) if j[0] >= 0 else None, settings)


def finish_record(d, rec, term, settings):
    """Freeze C and O after T; cut after T when early ray termination is on."""
    C = rec["composited_colors"].astype(np.float32, copy=True)
    O = rec["composited_opacities"].astype(np.float32, copy=True)
    colors = rec["colors"].astype(np.float32, copy=False)
    opac = rec["opacities"].astype(np.float32, copy=False)
    if term is not None:
        C[term + 1:] = C[term]
        O[term + 1:] = O[term]
        if settings.early_ray_termination:
            end = term + 1
            d, colors, opac, C, O = d[:end], colors[:end], opac[:end], C[:end], O[:end]
    # a ray without samples (a miss) leaves the pixel to the background
    color = np.r_[C[-1], O[-1]].astype(np.float32) if len(O) else np.zeros(4, np.float32)
    return Composite(np.asarray(d, np.float32), colors, opac, C, O, term, color)


#: The legend of the ray calculation window (the thesis's Figure 10a).
LEGEND = (
    ("d", "density of the sample"),
    ("c & o", "colour and opacity of the sample, from the transfer function (accumulate "
              "with opacity correction: o corrected for the sample distance)"),
    ("C", "composited colour, premultiplied by O (average, maximum, first: f.rgb x f.a), so "
          "the pixel is C + (1 - O) x background"),
    ("O", "composited opacity"),
    ("T", "termination: once true, C and O no longer change"),
    ("X", "opacity cutoff value"),
    ("Y", "density matching value"),
    ("f", "the transfer function: density to colour and opacity"),
)

#: The formulas of each method, as text (C_0 = (0, 0, 0), O_0 = 0).
FORMULAS = {
    "accumulate": ("C_n = C_(n-1) + (1 - O_(n-1)) * o_n * c_n\n"
                   "O_n = O_(n-1) + (1 - O_(n-1)) * o_n\n"
                   "T = O_n >= X"),
    "average": ("C_n, O_n = f((l_1 d_1 + ... + l_n d_n) / (l_1 + ... + l_n))\n"
                "(l_i: the length sample i stands for; all equal but a ray's last,\n"
                " so this is the mean (d_1 + ... + d_n) / n until the last sample)"),
    "maximum": ("C_n, O_n = f(max(d_1, ..., d_n))"),
    "first": ("C_n, O_n = f(Y) if some d_i >= Y with i <= n, else f(0)\n"
              "T = d_n >= Y (the first sample at or past the matching value)"),
}

#: What each option of :class:`~raycast_core.settings.Settings` changes in the formulas.
OPTION_FORMULAS = {
    "preintegrated": ("pre-integrated: row n is segment n, from front density d_(n-1) (d_0 at\n"
                      " the entry point) to back density d_n; o_n c_n = E(d_(n-1), d_n, l_n) and\n"
                      " o_n = 1 - exp(-tau(d_(n-1), d_n, l_n)): the emission and absorption of a\n"
                      " density varying linearly along the segment, from a pre-integrated table"),
    "exact_maximum": ("exact maximum: max over the chord up to the end of segment n of the\n"
                      " trilinear density (a cubic in each cell), not only over the samples"),
    "hit_linear": ("hit: where the line between d_(n-1) and d_n reaches Y (hit refinement:\n"
                   " linear)"),
    "hit_bisect": ("hit: bisection of the trilinear density between samples n-1 and n\n"
                   " (hit refinement: bisect)"),
    "jitter": ("jitter: each ray's samples sit at one random fraction of their segments\n"
               " (a hash of the ray and jitter_seed) instead of the midpoints"),
    "shading": ("shading: C = f(Y).rgb f(Y).a (k_a + (1 - k_a) |N . L|) from the hit on: N the\n"
                " density gradient's direction at the hit, L back along the ray, k_a ambient"),
}
