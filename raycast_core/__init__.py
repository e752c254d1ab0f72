"""Virtual Ray Caster core: a pure NumPy volume ray caster whose every ray can be inspected."""
from .volume import Volume

__all__ = ["Volume"]
__version__ = "0.1.0"
