"""Ray casting settings, checked on creation."""

import dataclasses
import math

__all__ = ["Settings", "METHODS"]

#: The compositing methods, in the thesis's order.
METHODS = ("accumulate", "average", "maximum", "first")


def _check_unit(name, value):
    value = _check_real(name, value, "in [0, 1]")
    if not 0.0 <= value <= 1.0:
        raise ValueError(f"{name} must be in [0, 1]; got {value!r}")
    return value


def _check_real(name, value, allowed):
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number {allowed}; got {value!r}") from None
    if not math.isfinite(value):
        raise ValueError(f"{name} must be a finite number {allowed}; got {value!r}")
    return value


@dataclasses.dataclass(frozen=True)
class Settings:
    """How rays are cast and composited.

    Parameters
    ----------
    method : {'accumulate', 'average', 'maximum', 'first'}
        The compositing method.
    sample_distance : float
        Distance between samples along a ray, in world units (> 0).
    opacity_cutoff : float
        Accumulate stops once the composited opacity reaches this value (X), in [0, 1].
    density_matching_value : float
        The density that First looks for (Y), in [0, 1].
    early_ray_termination : bool
        Stop sampling once T is true. The composited colour is the same either
        way; only the recorded (drawn) samples differ.
    opacity_correction : bool
        Scale sample opacities to their segment length (accumulate only).
    reference_distance : float
        The segment length at which the table's alpha is used as it is (> 0).
    background : (float, float, float)
        Colour behind the volume, each in [0, 1].
    supersampling : int
        s x s rays per pixel, s in 1-4.

    Examples
    --------
    >>> Settings(method="maximum").sample_distance
    0.1
    >>> Settings(sample_distance=0)
    Traceback (most recent call last):
    ...
    ValueError: sample_distance must be > 0; got 0.0
    """

    method: str = "accumulate"
    sample_distance: float = 0.1
    opacity_cutoff: float = 0.99
    density_matching_value: float = 0.5
    early_ray_termination: bool = False
    opacity_correction: bool = True
    reference_distance: float = 0.1
    background: tuple = (0.0, 0.0, 0.0)
    supersampling: int = 1

    def __post_init__(self):
        set_ = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731 (frozen dataclass)
        if self.method not in METHODS:
            raise ValueError(f"method must be one of {', '.join(METHODS)}; got {self.method!r}")
        for name in ("sample_distance", "reference_distance"):
            v = _check_real(name, getattr(self, name), "> 0")
            if v <= 0:
                raise ValueError(f"{name} must be > 0; got {v!r}")
            set_(name, v)
        set_("opacity_cutoff", _check_unit("opacity_cutoff", self.opacity_cutoff))
        set_("density_matching_value",
             _check_unit("density_matching_value", self.density_matching_value))
        for name in ("early_ray_termination", "opacity_correction"):
            v = getattr(self, name)
            if not isinstance(v, (bool, int)) or v not in (0, 1):
                raise ValueError(f"{name} must be True or False; got {v!r}")
            set_(name, bool(v))
        try:
            bg = tuple(self.background)
        except TypeError:
            raise ValueError(f"background must be 3 values in [0, 1]; got {self.background!r}") from None
        if len(bg) != 3:
            raise ValueError(f"background must be 3 values in [0, 1]; got {self.background!r}")
        set_("background", tuple(_check_unit("background", c) for c in bg))
        s = self.supersampling
        if isinstance(s, bool) or not isinstance(s, int) and not (isinstance(s, float) and s.is_integer()):
            raise ValueError(f"supersampling must be an integer in 1-4; got {s!r}")
        if not 1 <= int(s) <= 4:
            raise ValueError(f"supersampling must be an integer in 1-4; got {s!r}")
        set_("supersampling", int(s))

    def replace(self, **changes):
        """A copy with some fields changed (checked again)."""
        return dataclasses.replace(self, **changes)
