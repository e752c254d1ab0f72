"""The core's colours in Blender: display (sRGB-encoded) values, written as scene-linear.

The core's colours (the transfer function's RGBA, composited colours, the
background, the PNGs it writes) are display values, as the thesis's colour tables
are. Blender keeps colour attributes, material and Color Ramp colours in
scene-linear space and encodes them for the display, so the add-on converts RGB
(never alpha) with the exact sRGB transfer function wherever it writes the core's
colours into Blender data, and back where it reads them (the Color Ramp editor).
8-bit images (the render preview, the histogram) and icons are display images:
their pixels are the core's values as they are.

With the Standard view transform (no look, exposure 0, gamma 1: set by
:func:`use_standard_view` at set-up) and an sRGB display, Blender then shows a
colour written here as exactly the core's value; AgX or Filmic would tone-map it.

>>> srgb_to_linear([0.5, 0.04045, 1.0, 0.0]).round(5).tolist()
[0.21404, 0.00313, 1.0, 0.0]
>>> linear_to_srgb(srgb_to_linear([0.2, 0.7])).round(12).tolist()
[0.2, 0.7]
>>> rgba_to_linear([(0.5, 0.5, 0.5, 0.5)]).round(4).tolist()
[[0.214, 0.214, 0.214, 0.5]]
"""

import numpy as np

__all__ = ["srgb_to_linear", "linear_to_srgb", "rgba_to_linear", "rgba_to_srgb",
           "STANDARD_VIEW", "use_standard_view"]

# the sRGB transfer function (IEC 61966-2-1)
_A = 0.055
_GAMMA = 2.4
_SRGB_KNEE = 0.04045
# the standard rounds this to 0.0031308; the exact image of the knee keeps the two
# functions each other's inverse there too (they differ by 3e-8 in between)
_LINEAR_KNEE = _SRGB_KNEE / 12.92
_SLOPE = 12.92


def srgb_to_linear(values):
    """Scene-linear values (float64) of sRGB-encoded ``values`` (any shape).

    Exact sRGB decoding; values outside [0, 1] are extended by symmetry below 0
    and by the power law above 1, so nothing becomes NaN.
    """
    v = np.asarray(values, np.float64)
    a = np.abs(v)
    out = np.where(a <= _SRGB_KNEE, a / _SLOPE, ((a + _A) / (1.0 + _A)) ** _GAMMA)
    return np.copysign(out, v)


def linear_to_srgb(values):
    """sRGB-encoded values (float64) of scene-linear ``values``: the inverse of
    :func:`srgb_to_linear`."""
    v = np.asarray(values, np.float64)
    a = np.abs(v)
    out = np.where(a <= _LINEAR_KNEE, a * _SLOPE, (1.0 + _A) * a ** (1.0 / _GAMMA) - _A)
    return np.copysign(out, v)


def _rgb_only(values, fn):
    v = np.array(values, np.float64)  # a copy: alpha (and anything after RGB) stays as it is
    if v.shape[-1] < 3:
        raise ValueError(f"colours need at least 3 components; got shape {v.shape}")
    v[..., :3] = fn(v[..., :3])
    return v


def rgba_to_linear(values):
    """Colours (..., 3 or 4) with RGB decoded from sRGB to scene-linear; alpha unchanged."""
    return _rgb_only(values, srgb_to_linear)


def rgba_to_srgb(values):
    """Colours (..., 3 or 4) with RGB encoded from scene-linear to sRGB; alpha unchanged."""
    return _rgb_only(values, linear_to_srgb)


#: The colour management under which Blender shows the core's colours as they are.
STANDARD_VIEW = (("view_transform", "Standard"), ("look", "None"), ("exposure", 0.0),
                 ("gamma", 1.0), ("use_curve_mapping", False), ("use_white_balance", False))


def use_standard_view(scene):
    """Set the scene's view transform to Standard (no look, exposure 0, gamma 1, no curves).

    Then a colour the add-on wrote (linearised) is shown as the core's value on an
    sRGB display, instead of tone-mapped by AgX or Filmic. The display device is the
    user's monitor and is left alone. Returns ``[(setting, old, new), ...]`` for the
    settings that changed (empty when they were already so).
    """
    vs = scene.view_settings
    changed = []
    for key, value in STANDARD_VIEW:
        if not hasattr(vs, key):  # e.g. white balance is new in Blender 4.3
            continue
        old = getattr(vs, key)
        same = abs(old - value) <= 1e-9 if isinstance(value, float) else old == value
        if not same:
            setattr(vs, key, value)
            changed.append((key, old, value))
    return changed
