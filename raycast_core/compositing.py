"""Front-to-back compositing: accumulate, average, maximum and first.

Each method is a small state machine over blocks of samples of many rays at once, shape
(B, R): consecutive samples by rays (sample-major, so that one sample of every ray is a
contiguous row). The whole-image renderer and the per-ray records run the same code, so they
agree sample by sample.

Accumulate works in optical depth: with ``tau_n = -ln(1 - o_n)`` the transmittance before
sample n is ``exp(-(tau_1 + ... + tau_(n-1)))``. Within a block the sums are float32 (at most a
few dozen terms); from block to block the transmittance and the colour are carried in float64,
so 10^4 or more samples per ray stay within 1e-6 of a float64 computation (a float32 product
of 1 - o_n drifts by 1e-4 there, as each factor near 1 rounds the same way).
"""

import copy
from dataclasses import dataclass
from typing import Optional

import numpy as np

from .settings import Settings

__all__ = ["composite", "Composite", "FORMULAS", "LEGEND"]

# float32 rounding of 1 - prod(1 - o) against the cutoff
_CUTOFF_TOLERANCE = 2e-7
# optical depth standing for "opaque" (exp(-80) ~ 2e-35: zero for every output, finite in sums)
_TAU_MAX = np.float32(80.0)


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


class _Accumulate(_Method):
    terminates = True
    per_ray = ("C", "T")

    def __init__(self, n_rays, settings, tf):
        super().__init__(n_rays, settings, tf)
        self.C = np.zeros((n_rays, 3), np.float64)
        self.T = np.ones(n_rays, np.float64)  # transmittance, O = 1 - T

    def samples(self, d, lengths, valid):
        """Per sample: the table's (r, g, b, alpha), the opacity o and the optical depth
        tau = -ln(1 - o), and the premultiplied emission (o r, o g, o b); all (B, R)."""
        r, g, b, alpha = self.tf.channels(d)
        alpha *= valid
        s = self.settings
        with np.errstate(divide="ignore"):
            lr = np.log1p(-alpha)      # -inf where alpha = 1
        if s.opacity_correction:
            ratio = lengths / np.float32(s.reference_distance)
            ratio *= valid             # 0 * -inf would be NaN: invalid alpha is 0 already
            lr *= ratio
        a = np.expm1(lr)
        np.negative(a, out=a)
        tau = np.negative(lr, out=lr)
        np.minimum(tau, _TAU_MAX, out=tau)
        return (r, g, b, alpha), a, tau, (a * r, a * g, a * b)

    def step(self, d, lengths, valid, record):
        table, a, tau, emission = self.samples(d, lengths, valid)
        B, R = tau.shape
        f64 = record  # records: float64 all along (blocks are long, rays few)
        cum = np.empty((B + 1, R), np.float64 if f64 else np.float32)
        cum[0] = 0.0
        np.cumsum(tau, axis=0, out=cum[1:]) if f64 else _column_cumsum(tau, cum)
        trans = np.exp(-cum)                        # (B + 1, R): before sample 1 .. after B
        T0 = self.T if f64 else self.T.astype(np.float32)
        trans *= T0
        before, after = trans[:-1], trans[1:]
        X = self.settings.opacity_cutoff
        reached = (1.0 - after) >= (X - _CUTOFF_TOLERANCE)
        reached &= valid
        j = _first_true(reached)
        done = j >= 0
        if done.any():
            # samples after the one that reaches the cutoff add nothing
            cut = np.arange(B)[:, None] > np.where(done, j, B)[None, :]
            before = np.where(cut, 0.0, before).astype(before.dtype, copy=False)
        rec = None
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
        depth = cum[last, np.arange(R)].astype(np.float64)
        self.T = self.T * np.exp(-depth)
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
        E, a, tau = self.table.segments(front, back, lengths)
        a *= valid
        tau *= valid
        for e in E:
            e *= valid
        # the segment's colour (E / a): what the row's c shows, so that o c = E
        with np.errstate(divide="ignore", invalid="ignore"):
            c = [np.where(a > 0, e / a, 0.0).astype(np.float32) for e in E]
        return (c[0], c[1], c[2], a), a, tau, E


def _column_cumsum(x, out):
    """``out[1:] = cumsum(x, axis=0)`` for (B, R) float32, row by row (faster than
    ``np.cumsum`` along a short axis)."""
    acc = out[0]
    for i in range(x.shape[0]):
        acc = np.add(acc, x[i], out=out[i + 1])
    return out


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
    ("c & o", "colour and opacity of the sample, from the transfer function"),
    ("C", "composited colour"),
    ("O", "composited opacity"),
    ("T", "termination: when true, later samples no longer change C and O"),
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
    "hit_linear": ("hit: where the line between d_(n-1) and d_n reaches Y (hit_refinement linear)"),
    "hit_bisect": ("hit: bisection of the trilinear density between samples n-1 and n\n"
                   " (hit_refinement bisect)"),
    "jitter": ("jitter: each ray's samples sit at one random fraction of their segments\n"
               " (a hash of the ray and jitter_seed) instead of the midpoints"),
}
