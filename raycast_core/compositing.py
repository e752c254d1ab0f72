"""Front-to-back compositing: accumulate, average, maximum and first.

Each method is a small state machine over blocks of samples of many rays at
once, shape (R, B): rays by consecutive samples. The whole-image renderer and
the per-ray records run the same code, so they agree sample by sample.
"""

import copy
from dataclasses import dataclass
from typing import Optional

import numpy as np

from .settings import Settings
from .transfer import correct_opacity

__all__ = ["composite", "Composite", "FORMULAS", "LEGEND"]

# float32 rounding of 1 - prod(1 - o) against the cutoff
_CUTOFF_TOLERANCE = 2e-7


class _Method:
    """State of one compositing method for R rays."""

    terminates = False
    per_ray = ()  # names of the per-ray state arrays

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
        self.C = np.zeros((n_rays, 3), np.float32)
        self.T = np.ones(n_rays, np.float32)  # transmittance, O = 1 - T

    def opacities(self, alpha, lengths):
        s = self.settings
        if s.opacity_correction:
            return correct_opacity(alpha, lengths, s.reference_distance)
        return alpha

    def step(self, d, lengths, valid, record):
        r, g, b, alpha = self.tf.channels(d)
        a = self.opacities(alpha, lengths)
        a = np.where(valid, a, np.float32(0.0))
        one_minus = 1.0 - a
        t_after = np.cumprod(one_minus, axis=1, dtype=np.float32)
        t_after *= self.T[:, None]
        t_before = np.empty_like(t_after)
        t_before[:, 0] = self.T
        t_before[:, 1:] = t_after[:, :-1]
        weight = t_before
        weight *= a
        O = 1.0 - t_after
        reached = valid & (O >= np.float32(self.settings.opacity_cutoff - _CUTOFF_TOLERANCE))
        j = _first_true(reached)
        done = j >= 0
        last = np.where(done, j, d.shape[1] - 1)
        rows = np.arange(d.shape[0])
        rec = None
        if record:
            C = np.stack([np.cumsum(weight * c, axis=1, dtype=np.float32) for c in (r, g, b)],
                         axis=-1)
            C += self.C[:, None, :]
            self.C = C[rows, last]
            rgba = np.stack([r, g, b, alpha], axis=-1)
            rec = dict(colors=rgba, opacities=a, composited_colors=C, composited_opacities=O)
        else:
            # only the end value is needed: samples after T weigh nothing
            if done.any():
                weight[np.arange(d.shape[1])[None, :] > last[:, None]] = 0.0
            self.C = self.C + np.stack([np.einsum("ij,ij->i", weight, c) for c in (r, g, b)],
                                       axis=-1)
        self.T = t_after[rows, last]
        return j, rec

    def final(self):
        return self.C, 1.0 - self.T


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
            running = np.cumsum(wd, axis=1) + self.total[:, None]
            covered = np.cumsum(w, axis=1) + self.length[:, None]
            mean = (running / np.where(covered > 0, covered, 1.0)).astype(np.float32)
            rec = _premultiplied_record(self.tf, d, mean)
        self.total = self.total + wd.sum(axis=1)
        self.length = self.length + w.sum(axis=1)
        return np.full(d.shape[0], -1), rec

    def final(self):
        mean = (self.total / np.where(self.length > 0, self.length, 1.0)).astype(np.float32)
        c = self.tf.premultiplied(mean)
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
            running = np.maximum.accumulate(dv, axis=1)
            np.maximum(running, self.peak[:, None], out=running)
            rec = _premultiplied_record(self.tf, d, running)
        self.peak = np.maximum(self.peak, dv.max(axis=1))
        return np.full(d.shape[0], -1), rec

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
            after = np.cumsum(match, axis=1) > 0
            after |= self.found[:, None]
            c = np.where(after[..., None], self.match_color, self.miss_color).astype(np.float32)
            rec = dict(colors=self.tf(d), opacities=self.tf(d)[..., 3],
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
    """Index of the first True along axis 1, or -1."""
    if mask.shape[1] == 0:
        return np.full(mask.shape[0], -1)
    j = mask.argmax(axis=1)
    return np.where(mask[np.arange(mask.shape[0]), j], j, -1)


METHOD_CLASSES = {"accumulate": _Accumulate, "average": _Average,
                  "maximum": _Maximum, "first": _First}


def method_state(n_rays, settings, tf):
    """A fresh compositing state for ``n_rays`` rays."""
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
    d = np.asarray(densities, dtype=np.float32).reshape(1, -1)
    n = d.shape[1]
    if segment_lengths is None:
        lengths = np.full((1, n), settings.sample_distance, np.float32)
    else:
        lengths = np.asarray(segment_lengths, dtype=np.float32).reshape(1, -1)
        if lengths.shape != d.shape:
            raise ValueError(f"segment_lengths has {lengths.shape[1]} values for {n} densities")
        if np.any(~np.isfinite(lengths)) or np.any(lengths <= 0):
            raise ValueError("segment_lengths must be finite and > 0")
    state = method_state(1, settings, transfer_function)
    j, rec = state.step(d, lengths, np.ones_like(d, bool), record=True)
    return finish_record(d[0], {k: v[0] for k, v in rec.items()},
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
