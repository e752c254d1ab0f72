"""The ray calculation window's content (the thesis's Figures 9-10), as plain data.

For a :class:`raycast_core.RayRecord`: the legend, the formulas of its compositing
method, and its breakdown table (n, d, c & o, C, O to 3 decimals, with the "Ray
Termination" row) in pages, so a long ray does not make an endless panel.
"""

import math

from . import raycast_core as rc

__all__ = ["LEGEND", "legend", "formula_lines", "page_count", "page_of", "fmt", "row_cells",
           "record_of_selection", "summary"]

LEGEND = rc.LEGEND


def legend():
    """``[(symbol, meaning)]``: d, c & o, C, O, T, X, Y, f."""
    return list(LEGEND)


def formula_lines(method, settings=None):
    """The formulas of a compositing method, one line each (C_0 = (0, 0, 0), O_0 = 0); with
    ``settings`` (``rc.Settings``), also what its accuracy options change."""
    lines = []
    for line in rc.formulas(method, settings).split("\n"):
        if line.startswith(" ") and lines:   # a continuation: the panel wraps to its width
            lines[-1] += line
        else:
            lines.append(line)
    return ["C_0 = (0, 0, 0),  O_0 = 0"] + lines


def page_count(n_rows, per_page):
    """Pages needed for ``n_rows`` table rows (at least 1)."""
    return max(1, math.ceil(n_rows / max(1, per_page)))


def page_of(rows, page, per_page):
    """``(rows of the page, page clamped to the pages there are, number of pages)``."""
    pages = page_count(len(rows), per_page)
    page = max(0, min(int(page), pages - 1))
    start = page * per_page
    return rows[start:start + per_page], page, pages


def fmt(v, decimals=3):
    return f"{v:.{decimals}f}"


def row_cells(row, decimals=3):
    """The text of one table row: ``{"n", "d", "c", "o", "C", "O"}``, or the termination row's
    ``{"label": "Ray Termination"}``."""
    if row.get("n") is None:
        return {"label": row.get("label", "Ray Termination")}
    return {
        "n": str(row["n"]),
        "d": fmt(row["density"], decimals),
        "c": " ".join(fmt(v, decimals) for v in row["color"][:3]),
        "o": fmt(row["opacity"], decimals),
        "C": " ".join(fmt(v, decimals) for v in row["composited_color"]),
        "O": fmt(row["composited_opacity"], decimals),
    }


def record_of_selection(records, sub_ray):
    """The record the calculation shows: sub-ray ``sub_ray`` of the pixel's records (clamped)."""
    if not records:
        return None
    return records[max(0, min(int(sub_ray), len(records) - 1))]


def summary(record):
    """One line about the ray: samples, whether and where it terminated."""
    if not record.hit:
        return "The ray misses the voxel grid: no samples, the pixel shows the background"
    n = len(record)
    text = f"{n} sample{'s' if n != 1 else ''} from t = {record.t_in:.3f} to {record.t_out:.3f}"
    if record.termination_index is not None:
        text += f"; T at sample {record.termination_index + 1}"
    if record.method == "first" and record.hit_t is not None:
        how = record.settings.hit_refinement
        text += f"; hit at t = {record.hit_t:.3f}" + (
            f" ({how} between two samples)" if how != "none" else " (the sample)")
    return text
