"""The sticks service (autopilot.shell.sticks) as build_services wires it, on a real core in memory: which
MANUAL_CONTROL and RC_CHANNELS_OVERRIDE frames reach the core's stick (ArduPilot's sender and target rules), the
PWM and z scales, and the stream's loss timed on the wall clock."""

import pytest

from autopilot.core.flight import Mode
from autopilot.core.params import ParamSet
from autopilot.shell.sticks import stick_of_pwm
from autopilot.wire.dialect import codec

from .shell_rig import COMPID, SYSID, Rig

pytestmark = pytest.mark.unit

NO_CHANGE = 65535  # RC_CHANNELS_OVERRIDE: UINT16_MAX ignores the channel


class Recording(Rig):
    """A rig whose core records the sticks handed to it (and still flies them)."""

    def __init__(self, params=None) -> None:
        super().__init__(params, spied=True)
        self.sticks: list[float | None] = []
        fly = self.core.pilot_input

        def record(stick, time_s, lost_action=0):
            self.sticks.append(stick)
            fly(stick, time_s, lost_action)

        self.core.pilot_input = record


def manual(rig, z, target=SYSID, mav=None):
    return rig.send(rig.gcs_mav.manual_control_encode(target, 0, 0, z, 0, 0), mav=mav)


def override(rig, chan3, target=(SYSID, 0), mav=None):
    chans = [NO_CHANGE, NO_CHANGE, chan3] + [NO_CHANGE] * 5
    return rig.send(rig.gcs_mav.rc_channels_override_encode(*target, *chans), mav=mav)


def test_manual_control_z_is_the_stick_int16_max_releases_and_negative_is_ignored():
    rig = Recording()
    for z in (0, 500, 1000, 1500, -200, 32767):
        manual(rig, z)
    assert rig.sticks == [0.0, 500.0, 1000.0, 1000.0, None]


def test_rc_override_channel_3_in_pwm_zero_releases_uint16_max_ignores():
    rig = Recording()
    for pwm in (1000, 1500, 1800, 2000, 900, 2200, NO_CHANGE, 0):
        override(rig, pwm)
    assert rig.sticks == [0.0, 500.0, 800.0, 1000.0, 0.0, 1000.0, None]
    assert stick_of_pwm(1250) == pytest.approx(250.0)


def test_only_the_gcs_in_control_and_frames_for_us_reach_the_stick():
    rig = Recording()
    other = codec(245, 190)  # MAVSDK's system id: not SYSID_MYGCS 255
    manual(rig, 700, mav=other)
    override(rig, 1700, mav=other)
    manual(rig, 700, target=SYSID + 1)
    manual(rig, 700, target=0)  # MANUAL_CONTROL's target is a system id, not a broadcast (ArduPilot's rule)
    override(rig, 1700, target=(SYSID + 1, 0))
    override(rig, 1700, target=(SYSID, COMPID + 1))
    assert rig.sticks == []
    override(rig, 1700, target=(0, 0))  # broadcast: ours
    override(rig, 1700, target=(SYSID, COMPID))
    assert rig.params.set("SYSID_MYGCS", 245)[0]
    manual(rig, 700, mav=other)
    assert rig.sticks == [700.0, 700.0, 700.0]
    assert rig.params.set("RC_OVERRIDE_TIME", 0)[0]  # ArduPilot's: overrides off
    manual(rig, 300, mav=other)
    assert rig.sticks == [700.0, 700.0, 700.0]


def test_a_high_stick_from_the_gcs_refuses_arming_in_alt_hold():
    rig = Rig().ready()
    assert rig.core.set_mode(int(Mode.ALT_HOLD)).ok
    manual(rig, 900)
    assert rig.core.arm().reason == "Arm: Throttle too high"
    override(rig, 1500)
    assert rig.core.arm().ok


def test_the_stream_lost_for_rc_override_time_of_wall_time_gives_the_failsafe():
    rig = Recording(ParamSet({"RC_OVERRIDE_TIME": 2.0, "FS_THR_ENABLE": 3})).flying(5.0)
    assert rig.core.set_mode(int(Mode.LOITER)).ok
    manual(rig, 500)
    rig.run_for(30.0)  # vehicle time passes, wall time does not: a fast lockstep run trips nothing
    rig.services.sticks.check_link()
    assert rig.core.mode == Mode.LOITER and rig.gcs_lost_calls == 0
    rig.wall_s += 2.5
    rig.services.sticks.check_link()
    assert rig.core.mode == Mode.LAND and rig.gcs_lost_calls == 1 and rig.sticks[-1] is None
    rig.wall_s += 10.0
    rig.services.sticks.check_link()  # once per loss
    assert rig.gcs_lost_calls == 1
    assert "Radio Failsafe: LAND" in [text for _, text in rig.core.drain_events()]


def test_no_failsafe_before_a_stick_or_after_a_release_and_none_with_minus_one():
    rig = Rig(ParamSet({"RC_OVERRIDE_TIME": 1.0})).flying(5.0)
    assert rig.core.set_mode(int(Mode.ALT_HOLD)).ok
    rig.wall_s += 5.0
    rig.services.sticks.check_link()  # nothing heard yet
    override(rig, 1500)
    override(rig, 0)  # released: the pilot let go
    rig.wall_s += 5.0
    rig.services.sticks.check_link()
    assert rig.params.set("RC_OVERRIDE_TIME", -1)[0]
    override(rig, 1500)
    rig.wall_s += 500.0
    rig.services.sticks.check_link()
    assert rig.core.mode == Mode.ALT_HOLD and rig.gcs_lost_calls == 0 and rig.core.failsafes == 0
