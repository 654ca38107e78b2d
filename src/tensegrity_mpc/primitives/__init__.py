"""Human-engineered motion primitives: roll forward and back, clockwise and
counter-clockwise turns, defined on one face and remapped by the prism's symmetry."""

from tensegrity_mpc.primitives.gaits import NAMES, GaitLibrary, load_gait_library
from tensegrity_mpc.primitives.runner import PrimitiveResult, PrimitiveRunner, execute

__all__ = [
    "NAMES",
    "GaitLibrary",
    "PrimitiveResult",
    "PrimitiveRunner",
    "execute",
    "load_gait_library",
]
