"""drake_rbfn: adaptive RBFN tracking control of parallel manipulators, on Drake."""

from .fivebar import FiveBar
from .kinematics import FiveBarGeometry, FiveBarKinematics, SingularityMargin

__all__ = ["FiveBar", "FiveBarGeometry", "FiveBarKinematics", "SingularityMargin"]
__version__ = "0.1.0"
