"""Robot arms derived from URDF or DH at run time: :class:`Arm` (limits, frame kinematics, inverse
kinematics, Cartesian paths as joint references within the limits)."""

from .robot import *  # noqa: F401,F403
from .robot import __all__ as _robot

__all__ = [*_robot]
