"""scripts/encoder_floor.py against an independent route: the encoder's rounding error drawn
at random on the active joints and carried through the forward kinematics (no Jacobian), its
task-space RMS over the same path points. At 10 bits (a count of 6 mrad) the first-order
formula and the nonlinear map agree to well within the Monte Carlo's own spread."""

import importlib.util
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from drake_rbfn import load_mechanism, load_scenario
from drake_rbfn.diagram import make_path

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "encoder_floor.py"


@pytest.fixture(scope="module")
def encoder_floor():
    spec = importlib.util.spec_from_file_location("encoder_floor", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    try:
        spec.loader.exec_module(module)
        yield module
    finally:
        sys.modules.pop(spec.name, None)


def test_the_floor_is_the_rms_of_the_rounding_carried_through_the_kinematics(encoder_floor):
    scenario = load_scenario("circle_ctc")
    bits, samples, draws = 10, 41, 200
    floor = encoder_floor.floor_m(scenario, bits, samples=samples)

    mech = load_mechanism(scenario.mechanism)
    path = make_path(scenario)
    lsb = 2.0 * math.pi / 2**bits
    rng = np.random.default_rng(0)
    squares = []
    for t in np.linspace(0.0, scenario.duration_s, samples):
        x = np.asarray(path.evaluate(float(t))[0])
        q_a = mech.inverse_kinematics(x)
        for _ in range(draws):
            x_read = mech.forward_kinematics(q_a + rng.uniform(-lsb / 2, lsb / 2, q_a.size))
            squares.append(float(np.sum((x_read - x)[mech.translation_index] ** 2)))
    squares = np.asarray(squares)
    monte_carlo = math.sqrt(squares.mean())
    # the RMS's standard error: sd(squares) / sqrt(N) on the mean square, halved relative
    spread = 0.5 * squares.std() / math.sqrt(squares.size) / squares.mean()
    assert abs(floor / monte_carlo - 1.0) < 4.0 * spread + 1e-3, (floor, monte_carlo, spread)
    # and it scales as a count: 6 bits more, 64x less
    assert encoder_floor.floor_m(scenario, bits + 6, samples=samples) == pytest.approx(
        floor / 64.0, rel=1e-12)
