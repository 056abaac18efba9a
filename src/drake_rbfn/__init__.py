"""drake_rbfn: adaptive RBFN tracking control of parallel manipulators, on Drake."""

from .diagram import build_diagram
from .fivebar import FiveBar
from .kinematics import FiveBarGeometry, FiveBarKinematics, SingularityMargin
from .model import MechanismModel, load_model
from .scenario import Scenario, load_scenario, paper_scenarios
from .simulate import SimulationResult, simulate
from .sweep import SweepSpec, SweepTable, load_sweep_spec, sweep

__all__ = [
    "FiveBar",
    "FiveBarGeometry",
    "FiveBarKinematics",
    "MechanismModel",
    "Scenario",
    "SimulationResult",
    "SingularityMargin",
    "SweepSpec",
    "SweepTable",
    "build_diagram",
    "load_model",
    "load_scenario",
    "load_sweep_spec",
    "paper_scenarios",
    "simulate",
    "sweep",
]
__version__ = "0.1.0"
