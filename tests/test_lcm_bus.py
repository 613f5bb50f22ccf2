"""What every LCM connection shares: a message that does not decode is dropped, not raised."""

import logging

import pytest
from drake import lcmt_force_torque, lcmt_robot_state
from pydrake.common.value import AbstractValue

from vf_drake.lcm_bus import DroppingSerializer
from vf_drake.robot_lcm import MakeRobotStateMessage

GOOD = MakeRobotStateMessage(["j1", "j2"], [0.1, 0.2], 1.5)


@pytest.mark.parametrize(
    "junk",
    [b"", b"\x00garbage", GOOD.encode()[:-3], lcmt_force_torque().encode()],
    ids=["empty", "garbage", "truncated", "another_type"],
)
def test_a_message_that_does_not_decode_is_dropped_and_the_last_one_kept(junk, caplog):
    serializer = DroppingSerializer(lcmt_robot_state, "STATE")
    value = serializer.CreateDefaultValue()
    serializer.Deserialize(GOOD.encode(), value)
    with caplog.at_level(logging.WARNING, logger="vf_drake"):
        for _ in range(3):
            serializer.Deserialize(junk, value)
    assert serializer.dropped == 3
    kept = value.get_value()
    assert kept.utime == GOOD.utime and list(kept.joint_position) == pytest.approx([0.1, 0.2])
    # The first drop is logged, naming the channel and the type; the rest are counted.
    assert len(caplog.records) == 1, caplog.records
    assert "STATE: dropped a" in caplog.text and "not a lcmt_robot_state" in caplog.text


def test_a_good_message_is_decoded_as_drakes_own_serializer_does():
    serializer = DroppingSerializer(lcmt_robot_state, "STATE")
    value = AbstractValue.Make(lcmt_robot_state())
    serializer.Deserialize(GOOD.encode(), value)
    assert value.get_value().encode() == GOOD.encode()
    assert serializer.Serialize(value) == GOOD.encode() and serializer.dropped == 0
