"""The wire's messages: round trips bit for bit, every malformed message named in one line,
and the generated Python is what lcm-gen makes of the definitions today."""

from __future__ import annotations

import math

import numpy as np
import pytest

from conftest import load_script
from drake_rbfn.wire.messages import (
    MalformedMessageError,
    decode_command,
    decode_status,
    encode_command,
    encode_status,
)

generator = load_script("scripts/generate_lcmtypes.py")

# floats whose every bit matters: a round trip must keep them exactly
POSITION = [math.pi / 3, -1e-300, 2.0**-1074]
VELOCITY = [1.0 / 3.0, -0.0, 12345.678901234567]
TORQUE = [0.1 + 0.2, -7.25e-17, 19.0]


def test_a_status_round_trips_bit_for_bit_with_and_without_velocities():
    data = encode_status(7, 0.006, POSITION, VELOCITY, TORQUE)
    k, stamp, q, v, applied = decode_status(data, 3, needs_velocity=True)
    assert (k, stamp) == (7, 6000)
    for got, sent in ((q, POSITION), (v, VELOCITY), (applied, TORQUE)):
        assert np.asarray(got).tobytes() == np.asarray(sent, dtype=float).tobytes()
    without = encode_status(0, 0.0, POSITION, None, TORQUE)
    assert decode_status(without, 3, needs_velocity=False)[3] is None


def test_a_command_round_trips_bit_for_bit():
    k, stamp, tau = decode_command(encode_command(12, 0.012, np.array(TORQUE)), 3)
    assert (k, stamp) == (12, 12000)
    assert tau.tobytes() == np.asarray(TORQUE).tobytes()


GOOD = encode_status(3, 0.002, POSITION, VELOCITY, TORQUE)
COMMAND = encode_command(3, 0.0, TORQUE)


@pytest.mark.parametrize("data, joints, needs_velocity, message", [
    (b"", 3, True, "status of 0 bytes: not a lcmt_rbfn_status"),
    (COMMAND, 3, True, f"status of {len(COMMAND)} bytes: not a lcmt_rbfn_status"),
    (GOOD[:-5], 3, True, f"status of {len(GOOD) - 5} bytes: unpack requires a buffer"),
    (GOOD + b"\0", 3, True, f"status of {len(GOOD) + 1} bytes: 1 bytes after the message"),
    (GOOD, 2, True, "status 3: num_joints = 3, expected 2"),
    (encode_status(3, 0.0, POSITION, None, TORQUE), 3, True,
     "status 3: no velocities, and this controller reads measured velocities"),
    (encode_status(3, 0.0, POSITION, VELOCITY[:2], TORQUE), 3, False,
     "status 3: num_velocities = 2, expected 0 or 3"),
    (encode_status(-1, 0.0, POSITION, None, TORQUE), 3, False,
     "status -1: expected a sequence number >= 0"),
    (encode_status(3, 0.0, [0.1, math.nan, 0.2], None, TORQUE), 3, False,
     "status 3: position_rad = [0.1, nan, 0.2]: expected finite values"),
], ids=["empty", "a command", "truncated", "trailing byte", "joints", "no velocity",
        "velocities", "sequence", "nan"])
def test_a_malformed_status_is_named_in_one_line(data, joints, needs_velocity, message):
    with pytest.raises(MalformedMessageError) as error:
        decode_status(data, joints, needs_velocity)
    assert str(error.value).startswith(message)
    assert "\n" not in str(error.value)


def test_a_malformed_command_is_named_in_one_line():
    with pytest.raises(MalformedMessageError, match=r"^command answering status 4: torque_Nm = "
                       r"\[1.0, inf\]: expected finite values$"):
        decode_command(encode_command(4, 0.0, [1.0, math.inf]), 2)
    with pytest.raises(MalformedMessageError, match="num_joints = 2, expected 3"):
        decode_command(encode_command(4, 0.0, [1.0, 2.0]), 3)
    with pytest.raises(MalformedMessageError, match="^command of 80 bytes: not a lcmt_rbfn"):
        decode_command(GOOD[:80], 2)


def test_the_generated_python_is_what_lcm_gen_makes_of_the_definitions():
    """The kept lcmtypes/*.py against a fresh ``lcm-gen -p`` of lcmtypes/*.lcm (the
    generator's version line aside): regenerate with scripts/generate_lcmtypes.py."""
    assert {p.name for p in generator.definitions()} == {"lcmt_rbfn_command.lcm",
                                                         "lcmt_rbfn_status.lcm"}
    assert generator.differences() == []


def test_the_generation_check_sees_a_hand_edit(tmp_path):
    for path in generator.definitions():
        (tmp_path / path.name).write_text(path.read_text())
    for name, text in generator.kept().items():
        (tmp_path / name).write_text(text)
    assert generator.differences(tmp_path) == []
    edited = tmp_path / "lcmt_rbfn_status.py"
    edited.write_text(edited.read_text().replace('">qqi"', '"<qqi"'))
    assert generator.differences(tmp_path) == [
        "lcmt_rbfn_status.py: differs from what lcm-gen generates now"]
