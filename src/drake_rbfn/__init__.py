"""drake_rbfn: adaptive RBFN tracking control of parallel manipulators, on Drake."""

from .diagram import build_diagram
from .fivebar import FiveBar
from .kinematics import FiveBarGeometry, FiveBarKinematics, SingularityMargin
from .scenario import Scenario, load_scenario, paper_scenarios
from .simulate import SimulationResult, simulate

__all__ = [
    "FiveBar",
    "FiveBarGeometry",
    "FiveBarKinematics",
    "Scenario",
    "SimulationResult",
    "SingularityMargin",
    "build_diagram",
    "load_scenario",
    "paper_scenarios",
    "simulate",
]
__version__ = "0.1.0"
