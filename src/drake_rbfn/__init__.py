"""drake_rbfn: adaptive RBFN tracking control of parallel manipulators, on Drake.

The package by layer, each importing only the layers below it (``tests/test_layers.py``
keeps it so; ``docs/architecture.md`` draws it):

* :mod:`drake_rbfn.mechanisms` - a mechanism as data and its mathematics (URDF,
  description, :class:`Mechanism`, kinematics, dynamics, regressor, paths, the five-bar's
  closed forms);
* :mod:`drake_rbfn.systems` - the LeafSystems of the closed loop, one a file;
* the pipeline - :mod:`~drake_rbfn.scenario` (typed cases), :mod:`~drake_rbfn.plants`,
  :mod:`~drake_rbfn.diagram` (``build_diagram``), :mod:`~drake_rbfn.simulate`,
  :mod:`~drake_rbfn.metrics`;
* :mod:`drake_rbfn.viz` - figures, diagram pictures, animations;
* :mod:`drake_rbfn.studies` - reproduce, compare, analysis, demo, sweeps, tuning;
* :mod:`drake_rbfn.cli` - the ``drake-rbfn`` command.
"""

from .diagram import build_diagram
from .mechanisms.mechanism import Mechanism, load_mechanism
from .scenario import Scenario, load_scenario, paper_scenarios
from .simulate import SimulationResult, simulate

# The studies (sweeps, tuning) import matplotlib and more (0.7 s): loaded on first use, so a
# process that only simulates does not pay for them.
_LAZY = {
    "SweepSpec": ".studies.sweep", "SweepTable": ".studies.sweep",
    "load_sweep_spec": ".studies.sweep", "sweep": ".studies.sweep",
    "TuneSpec": ".studies.tune", "load_tune_spec": ".studies.tune", "tune": ".studies.tune",
}

__all__ = [
    "Mechanism",
    "Scenario",
    "SimulationResult",
    "SweepSpec",
    "SweepTable",
    "TuneSpec",
    "build_diagram",
    "load_mechanism",
    "load_scenario",
    "load_sweep_spec",
    "load_tune_spec",
    "paper_scenarios",
    "simulate",
    "sweep",
    "tune",
]
__version__ = "0.1.0"

_MOVED = {
    "FiveBar": 'load_mechanism("fivebar") (or load_mechanism("fivebar", com_scale=0.9) for '
    "the nominal model): one Mechanism type for every mechanism",
    "MechanismModel": "Mechanism (drake_rbfn.Mechanism): one type for every mechanism",
    "load_model": "load_mechanism (drake_rbfn.load_mechanism)",
    "FiveBarGeometry": "drake_rbfn.mechanisms.fivebar.kinematics.FiveBarGeometry",
    "FiveBarKinematics": "drake_rbfn.mechanisms.fivebar.kinematics.FiveBarKinematics "
    '(load_mechanism("fivebar").kinematics)',
    "SingularityMargin": "drake_rbfn.mechanisms.fivebar.kinematics.SingularityMargin",
}


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        value = getattr(importlib.import_module(_LAZY[name], __name__), name)
        globals()[name] = value
        return value
    if name in _MOVED:
        raise ImportError(f"drake_rbfn.{name} has moved: use {_MOVED[name]}")
    raise AttributeError(f"module 'drake_rbfn' has no attribute {name!r}")
