"""Downlink.send_now: a message out of turn (the landed state when it changes), on the links that stream it."""

from __future__ import annotations

import pytest

from autopilot.core.flight import FlightState

from .shell_rig import Rig, of_type

pytestmark = pytest.mark.unit


def test_send_now_reaches_every_link_streaming_it_once():
    rig = Rig().flying(3.0)
    rig.downlink.send_now("EXTENDED_SYS_STATE")
    for link in rig.links:
        [msg] = of_type(link.take(), "EXTENDED_SYS_STATE")
        assert msg.landed_state == FlightState.IN_AIR


def test_send_now_skips_a_link_that_switched_the_stream_off():
    rig = Rig()
    rig.streams.own(rig.b).set_rate("EXTENDED_SYS_STATE", 0.0)
    rig.downlink.send_now("EXTENDED_SYS_STATE")
    assert len(of_type(rig.a.take(), "EXTENDED_SYS_STATE")) == 1
    assert of_type(rig.b.take(), "EXTENDED_SYS_STATE") == []
    rig.streams.own(rig.a).set_rate("EXTENDED_SYS_STATE", 0.0)
    rig.downlink.send_now("EXTENDED_SYS_STATE")
    assert rig.a.take() == [] and rig.b.take() == []


def test_send_now_of_a_message_not_built_sends_nothing():
    rig = Rig()
    rig.downlink.send_now("NO_SUCH_MESSAGE")
    assert rig.a.take() == [] and rig.b.take() == []
