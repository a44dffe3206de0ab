"""Motion core: skeletons, motions, file formats, filters, gait cycles and procedural walkers."""

from .errors import GaitwebError, MissingJointsError, MotionFormatError, NotEnoughDataError
from .motion import Motion
from .skeleton import Skeleton

__all__ = ["GaitwebError", "MissingJointsError", "Motion", "MotionFormatError", "NotEnoughDataError", "Skeleton"]
