"""Shared fixtures: the paper's five-bar, its nominal model, and random workspace states."""

from __future__ import annotations

import importlib
import importlib.util
import os
import shutil
from dataclasses import dataclass

import numpy as np
import pytest

from drake_rbfn import Mechanism, load_mechanism

CIRCLE_CENTRE = np.array([0.066, 0.16])  # m, centre of the paper's circle (docs/scenario.md#circle)
CIRCLE_RADIUS = 0.05  # m
SAMPLE_RADIUS = 0.06  # m, a disc slightly larger than the circle
MAX_SPEED = 3.0  # rad/s, random active velocities in [-MAX_SPEED, MAX_SPEED]
SEED = 20140137  # fixed seed: Neurocomputing 137 (2014)


def pytest_configure(config):
    """The regressor cache of the test session in a folder of its own (a fresh one per run,
    unless DRAKE_RBFN_CACHE is set): tests neither read a user's entries nor leave any."""
    if not os.environ.get("DRAKE_RBFN_CACHE"):
        import tempfile

        os.environ["DRAKE_RBFN_CACHE"] = tempfile.mkdtemp(prefix="drake_rbfn_cache_")


def in_ci() -> bool:
    """True when the environment variable CI is set (the CI runner sets CI=true)."""
    return os.environ.get("CI", "").strip().lower() not in ("", "0", "false", "no")


def require(what: str, found, hint: str):
    """``found`` if it is truthy; else fail the test under CI, skip it elsewhere.

    CI installs every tool the tests use (``.ci/run``), so there a missing one is an error of
    the environment and must not pass as a skip.
    """
    if found:
        return found
    message = f"{what} is not available ({hint})"
    if in_ci():
        pytest.fail(f"{message}; CI is set, so a missing tool fails the run", pytrace=False)
    pytest.skip(message)


def require_tool(name: str, *, hint: str, path: str | None = None) -> str:
    """The executable ``name`` (``path`` if given, else found on PATH), as :func:`require`."""
    return require(f"the program {name!r}", path if path is not None else shutil.which(name),
                   hint)


def require_module(name: str, *, hint: str):
    """The imported Python package ``name``, as :func:`require`."""
    require(f"the Python package {name!r}", importlib.util.find_spec(name) is not None, hint)
    return importlib.import_module(name)


@dataclass(frozen=True)
class State:
    p: np.ndarray  # end-effector point, m
    q: np.ndarray  # active angles from the package's IK, rad
    v: np.ndarray  # active velocities, rad/s


@pytest.fixture(scope="session")
def bar() -> Mechanism:
    """The true plant's model (the paper's parameters)."""
    return load_mechanism("fivebar")


@pytest.fixture(scope="session")
def nominal() -> Mechanism:
    """The controllers' nominal model: COM distances scaled by 0.9."""
    return load_mechanism("fivebar", com_scale=0.9)


@pytest.fixture
def rng() -> np.random.Generator:
    """A freshly seeded generator per test, so every test is reproducible on its own."""
    return np.random.default_rng(SEED)


def _sample_states(bar: Mechanism, rng: np.random.Generator, n: int) -> list[State]:
    states: list[State] = []
    tries = 0
    while len(states) < n:
        tries += 1
        if tries > 20 * n:
            raise RuntimeError(f"only {len(states)} of {n} disc samples accepted by the IK")
        radius = SAMPLE_RADIUS * np.sqrt(rng.uniform())  # uniform over the disc's area
        angle = rng.uniform(0.0, 2.0 * np.pi)
        p = CIRCLE_CENTRE + radius * np.array([np.cos(angle), np.sin(angle)])
        try:
            q = bar.inverse_kinematics(p)
        except ValueError:
            continue  # outside the working mode or too near a singularity
        states.append(State(p=p, q=q, v=rng.uniform(-MAX_SPEED, MAX_SPEED, size=2)))
    return states


@pytest.fixture
def workspace_states(bar, rng):
    """``sample(n) -> list[State]``: random accepted workspace points with random velocities."""

    def sample(n: int) -> list[State]:
        return _sample_states(bar, rng, n)

    return sample


def load_script(relative_path: str):
    """Import a script of the repository (e.g. ``"scripts/plant_agreement_study.py"``) as a module.

    Registered in ``sys.modules`` under its stem, so that dataclasses resolve their annotations.
    """
    import importlib.util
    import sys
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / relative_path
    spec = importlib.util.spec_from_file_location(path.stem, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module
