"""StepDisturbance: ports, then its value before and after the step."""

import numpy as np
import pytest

from drake_rbfn.systems.disturbance import StepDisturbance


def make():
    return StepDisturbance(
        num_positions=4, active_velocity_index=[0, 2], magnitude_Nm=[1.0, -0.5], start_time_s=2.5
    )


def test_ports_and_sizes():
    system = make()
    assert system.num_input_ports() == 0
    assert system.GetOutputPort("generalized_force").size() == 4


# Around the step to the last float before it, and far beyond the breaks (t0 -+ 1 s) of the
# zero-order hold that produces it.
@pytest.mark.parametrize(
    "t, on",
    [(-100.0, False), (0.0, False), (2.4999, False), (np.nextafter(2.5, 0.0), False),
     (2.5, True), (3.5, True), (9.0, True), (1e6, True)],
)
def test_step_value(t, on):
    system = make()
    context = system.CreateDefaultContext()
    context.SetTime(t)
    out = system.GetOutputPort("generalized_force").Eval(context)
    # Applied force is -d_a on the active joints (d_a enters on the friction side).
    expected = np.array([-1.0, 0.0, 0.5, 0.0]) if on else np.zeros(4)
    np.testing.assert_array_equal(out, expected)
    np.testing.assert_array_equal(system.value(t), expected)


def test_bad_magnitude():
    with pytest.raises(ValueError, match="magnitude_Nm"):
        StepDisturbance(
            num_positions=4, active_velocity_index=[0, 2], magnitude_Nm=[1.0], start_time_s=0.0
        )
