"""One ray, inspected: every sample, its colour, and how the composited colour grew."""

import csv
import io
from dataclasses import dataclass
from typing import Optional

import numpy as np

from .compositing import FORMULAS, LEGEND, finish_record
from .render import _Rays, march
from .settings import Settings

__all__ = ["RayRecord", "cast_ray", "cast_pixel"]


@dataclass
class RayRecord:
    """A cast ray with all its samples (for drawing and for the breakdown table).

    Attributes
    ----------
    origin, direction : ndarray, shape (3,)
        World space; the direction has unit length.
    hit : bool
    t_in, t_out : float
        The chord through the grid box (0, 0 for a miss).
    t : ndarray of float64, shape (N,)
        Sample positions along the ray.
    segment_lengths : ndarray, shape (N,)
    positions : ndarray of float64, shape (N, 3)
        Sample positions in world space.
    densities : ndarray of float32, shape (N,)
    colors : ndarray of float32, shape (N, 4)
        Each sample's RGBA from the transfer function.
    opacities : ndarray of float32, shape (N,)
        Sample opacities after opacity correction (accumulate).
    composited_colors : ndarray of float32, shape (N, 3)
    composited_opacities : ndarray of float32, shape (N,)
    termination_index : int or None
        0-based index of the sample at which T became true.
    color : ndarray of float32, shape (4,)
        The pixel's RGBA: C + (1 - O) * background, alpha O.
    method : str
    settings : Settings
    """

    origin: np.ndarray
    direction: np.ndarray
    hit: bool
    t_in: float
    t_out: float
    t: np.ndarray
    segment_lengths: np.ndarray
    positions: np.ndarray
    densities: np.ndarray
    colors: np.ndarray
    opacities: np.ndarray
    composited_colors: np.ndarray
    composited_opacities: np.ndarray
    termination_index: Optional[int]
    color: np.ndarray
    settings: Settings

    @property
    def method(self):
        return self.settings.method

    @property
    def composited_color(self):
        """(C, O) at the end of the ray, before the background: shape (4,)."""
        if len(self.composited_opacities):
            return np.r_[self.composited_colors[-1], self.composited_opacities[-1]]
        return np.zeros(4, np.float32)

    @property
    def end_t(self):
        """Where the drawn ray inside the grid ends: the terminating sample with
        early ray termination on, else the exit point."""
        if self.termination_index is not None and self.settings.early_ray_termination:
            return float(self.t[self.termination_index])
        return float(self.t_out)

    def __len__(self):
        return len(self.t)

    def table(self):
        """The breakdown: one dict per sample, and a "Ray Termination" row after T.

        Rows: ``{"n": 1-based index, "density", "color" (r, g, b, a),
        "composited_color" (r, g, b), "composited_opacity"}``; the termination row
        is ``{"n": None, "label": "Ray Termination"}``.
        """
        rows = []
        for i in range(len(self.t)):
            rows.append({"n": i + 1, "density": float(self.densities[i]),
                         "color": tuple(float(c) for c in self.colors[i]),
                         "opacity": float(self.opacities[i]),
                         "composited_color": tuple(float(c) for c in self.composited_colors[i]),
                         "composited_opacity": float(self.composited_opacities[i])})
            if i == self.termination_index:
                rows.append({"n": None, "label": "Ray Termination"})
        return rows

    def table_text(self, decimals=3):
        """The breakdown table as aligned text (columns n, d, c & o, C, O)."""
        f = f"{{:.{decimals}f}}"
        lines = [f"{'n':>4}  {'d':>{decimals + 2}}  {'c & o':^{4 * (decimals + 3)}}  "
                 f"{'C':^{3 * (decimals + 3)}}  {'O':>{decimals + 2}}"]
        for row in self.table():
            if row["n"] is None:
                lines.append(f"{'':>4}  --- {row['label']} ---")
                continue
            c = " ".join(f.format(v) for v in row["color"][:3]) + " " + f.format(row["opacity"])
            C = " ".join(f.format(v) for v in row["composited_color"])
            lines.append(f"{row['n']:>4}  {f.format(row['density'])}  {c}  {C}  "
                         f"{f.format(row['composited_opacity'])}")
        if not self.hit:
            lines.append("      (the ray misses the voxel grid: no samples)")
        return "\n".join(lines)

    def table_csv(self, decimals=6):
        """The breakdown table as CSV text."""
        out = io.StringIO()
        w = csv.writer(out, lineterminator="\n")
        w.writerow(["n", "d", "c_r", "c_g", "c_b", "o", "C_r", "C_g", "C_b", "O"])
        for row in self.table():
            if row["n"] is None:
                w.writerow([row["label"]])
                continue
            w.writerow([row["n"], round(row["density"], decimals),
                        *(round(v, decimals) for v in row["color"][:3]),
                        round(row["opacity"], decimals),
                        *(round(v, decimals) for v in row["composited_color"]),
                        round(row["composited_opacity"], decimals)])
        return out.getvalue()

    def formulas(self):
        """The formulas of this ray's compositing method, as text."""
        return formulas(self.method)

    legend = LEGEND


def formulas(method):
    """The formulas of a compositing method, as text.

    >>> print(formulas("maximum"))
    C_n, O_n = f(max(d_1, ..., d_n))
    """
    if method not in FORMULAS:
        raise ValueError(f"unknown method {method!r}; one of {', '.join(FORMULAS)}")
    return FORMULAS[method]


def cast_ray(volume, tf, origin, direction, settings=None):
    """Cast one ray and record every sample.

    Parameters
    ----------
    volume : Volume
    tf : TransferFunction
    origin, direction : array_like, shape (3,)
        World space; the direction is normalised.
    settings : Settings, optional

    Returns
    -------
    RayRecord
    """
    return cast_rays(volume, tf, np.reshape(origin, (1, 3)), np.reshape(direction, (1, 3)),
                     settings)[0]


def cast_rays(volume, tf, origins, directions, settings=None):
    """Cast many rays and record every sample of each: a list of RayRecord."""
    settings = settings or Settings()
    rays = _Rays(volume, origins, directions, settings)
    N = rays.n.size
    C, O, term, blocks = march(volume, tf, rays, settings, np.arange(N), record=True)
    bg = np.asarray(settings.background, np.float32)
    records = []
    for i in range(N):
        parts = blocks[i]
        if parts:
            cat = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
        else:
            cat = {"t": np.zeros(0), "lengths": np.zeros(0), "densities": np.zeros(0, np.float32),
                   "colors": np.zeros((0, 4), np.float32), "opacities": np.zeros(0, np.float32),
                   "composited_colors": np.zeros((0, 3), np.float32),
                   "composited_opacities": np.zeros(0, np.float32)}
        ti = int(term[i]) if term[i] >= 0 else None
        comp = finish_record(cat["densities"], cat, ti, settings)
        n = len(comp.densities)
        t = cat["t"][:n]
        # the pixel takes the same C and O as the whole-image renderer
        rgba = np.r_[C[i] + (1.0 - O[i]) * bg, O[i]].astype(np.float32)
        records.append(RayRecord(
            origin=rays.origins[i].copy(), direction=rays.directions[i].copy(),
            hit=bool(rays.hit[i]), t_in=float(rays.t_in[i]), t_out=float(rays.t_out[i]),
            t=t, segment_lengths=cat["lengths"][:n],
            positions=rays.origins[i] + t[:, None] * rays.directions[i],
            densities=comp.densities, colors=comp.colors, opacities=comp.opacities,
            composited_colors=comp.composited_colors,
            composited_opacities=comp.composited_opacities,
            termination_index=ti, color=rgba, settings=settings))
    return records


def cast_pixel(volume, tf, camera, row, col, settings=None):
    """The s x s sub-ray records of one pixel (one record when supersampling is 1).

    The pixel's colour is the mean of the records' ``color``.
    """
    settings = settings or Settings()
    o, d = camera.subpixel_rays(row, col, settings.supersampling)
    return cast_rays(volume, tf, o, d, settings)
