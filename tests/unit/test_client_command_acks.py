"""VehicleClient.command: a resent command's late answers are not the next call's answer.

A fake vehicle on loopback answers ARM_DISARM. It holds its answer to a first attempt until the resend arrives, then
answers both at once (ACCEPTED, ACCEPTED): the client takes the first and returns, and the second is still on its way.
The next ARM_DISARM (a disarm the fake refuses) must get its own answer, DENIED, not that late ACCEPTED.
"""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs_scripts.client import CommandError

from .loopback_vehicle import LoopbackVehicle, connected

pytestmark = pytest.mark.unit  # a fake vehicle on loopback, no processes

ARM = mavlink.MAV_CMD_COMPONENT_ARM_DISARM


class LateAnswers(LoopbackVehicle):
    """Answers ARM_DISARM: an arm's first attempt only once its resend came (both then), a disarm DENIED."""

    def __init__(self, client_port: int) -> None:
        super().__init__(client_port)
        self.commands: list[tuple[float, int]] = []  # (param1, confirmation) of each COMMAND_LONG heard

    def ack(self, result: int) -> None:
        self.send(self.mav.command_ack_encode(ARM, result))

    def on_message(self, msg) -> None:
        if msg.get_type() != "COMMAND_LONG" or msg.command != ARM:
            return
        self.commands.append((msg.param1, msg.confirmation))
        if msg.param1 == 0.0:
            self.ack(mavlink.MAV_RESULT_DENIED)
        elif msg.confirmation == 1:  # the resend: the first attempt's answer, late, and this one's
            self.ack(mavlink.MAV_RESULT_ACCEPTED)
            self.ack(mavlink.MAV_RESULT_ACCEPTED)


@pytest.fixture
def pair():
    with connected(LateAnswers) as both:
        yield both


def test_a_late_answer_is_not_the_next_calls(pair):
    client, vehicle = pair
    assert client.command(ARM, 1, ack_timeout_s=0.3) == mavlink.MAV_RESULT_ACCEPTED
    assert vehicle.commands == [(1.0, 0), (1.0, 1)]  # answered on the resend
    with pytest.raises(CommandError) as refused:
        client.command(ARM, 0, ack_timeout_s=2.0)
    assert refused.value.result == mavlink.MAV_RESULT_DENIED
    assert client.late_acks == {}  # the late one was passed over, nothing is owed any more


def test_nothing_is_owed_after_a_first_answer(pair):
    client, vehicle = pair
    with pytest.raises(CommandError) as refused:
        client.command(ARM, 0, ack_timeout_s=2.0)
    assert refused.value.result == mavlink.MAV_RESULT_DENIED
    assert client.late_acks == {} and vehicle.commands == [(0.0, 0)]
