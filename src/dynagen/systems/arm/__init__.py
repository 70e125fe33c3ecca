"""Robot arms derived from URDF or DH at run time: :class:`Arm` (limits, frame kinematics, inverse
kinematics, Cartesian paths as joint references within the limits) and their identification (three
estimates side by side, physically consistent parameters, an identified URDF)."""

from .identification import *  # noqa: F401,F403
from .identification import __all__ as _identification
from .robot import *  # noqa: F401,F403
from .robot import __all__ as _robot

__all__ = [*_robot, *_identification]
