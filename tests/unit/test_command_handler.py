"""CommandHandler's vehicle commands without sockets: each command's ACCEPTED path and each refusal (result and
reason), checked against the real flight core's resulting state; the dispatch's UNSUPPORTED and FAILED; the
scripted commands (MAVLink Command Protocol; parameter meanings from common.xml).

Message and interval commands are in test_command_messages.py.
"""

import math

import pytest

from autopilot.core.flight import FlightState, Mode, Severity
from autopilot.core.params import ParamSet
from autopilot.core.records import CommandResult
from autopilot.shell.commands import FORCE_MAGIC, MODE_LIST, Command
from autopilot.shell.script import ScriptRunner
from autopilot.wire.dialect import MAV

from .shell_rig import ACCEPTED, DENIED, FAILED, GCS_COMP, GCS_SYS, UNSUPPORTED, Rig, statustexts

pytestmark = pytest.mark.unit

ARM = MAV.MAV_CMD_COMPONENT_ARM_DISARM
TAKEOFF = MAV.MAV_CMD_NAV_TAKEOFF
LAND = MAV.MAV_CMD_NAV_LAND
SET_MODE = MAV.MAV_CMD_DO_SET_MODE
RTL = MAV.MAV_CMD_NAV_RETURN_TO_LAUNCH
CHANGE_ALT = MAV.MAV_CMD_DO_CHANGE_ALTITUDE
REPOSITION = MAV.MAV_CMD_DO_REPOSITION
CALIBRATION = MAV.MAV_CMD_PREFLIGHT_CALIBRATION
REBOOT = MAV.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN
CUSTOM = MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
NAN = math.nan


# -- ARM_DISARM ---------------------------------------------------------------------------------------
def test_arm_accepted_once_prearm_checks_pass():
    rig = Rig().ready()
    assert rig.command(ARM, 1) == (ACCEPTED, "")
    assert rig.core.armed and rig.core.state == FlightState.ON_GROUND
    assert "Arming motors" in [t for _, t in rig.core.drain_events()]


def test_arm_refused_with_the_first_prearm_failure():
    rig = Rig()
    rig.run_for(0.2)  # baro still zeroing
    assert rig.command(ARM, 1) == (DENIED, "PreArm: baro not zeroed yet")
    assert not rig.core.armed


def test_arm_param1_other_than_0_or_1_denied():
    rig = Rig().ready()
    assert rig.command(ARM, 7) == (DENIED, "Arm: param1 must be 0 or 1")
    assert rig.command(ARM, NAN) == (DENIED, "Arm: param1 must be 0 or 1")
    assert not rig.core.armed


def test_force_arm_bypasses_the_checks_only_with_the_magic_number():
    rig = Rig()
    rig.run_for(0.2)
    assert rig.command(ARM, 1, 1.0)[0] == DENIED  # param2 1 is not force
    assert rig.command(ARM, 1, FORCE_MAGIC) == (ACCEPTED, "")
    assert rig.core.armed


def test_disarm_on_the_ground_accepted():
    rig = Rig().armed()
    assert rig.command(ARM, 0) == (ACCEPTED, "")
    assert not rig.core.armed


def test_disarm_in_the_air_refused_unless_forced():
    rig = Rig().flying()
    assert rig.command(ARM, 0) == (DENIED, "Disarm: vehicle in the air (use force)")
    assert rig.core.armed and rig.core.state == FlightState.IN_AIR
    assert rig.command(ARM, 0, FORCE_MAGIC) == (ACCEPTED, "")
    assert not rig.core.armed and rig.core.state == FlightState.ON_GROUND and rig.core.u == 0.0


# -- NAV_TAKEOFF ----------------------------------------------------------------------------------------
@pytest.mark.parametrize("alt", [NAN, 0.0])
def test_takeoff_nan_or_zero_uses_tkoff_alt(alt):
    rig = Rig(ParamSet({"TKOFF_ALT": 4.0})).armed()
    assert rig.command(TAKEOFF, 0, 0, 0, NAN, NAN, NAN, alt) == (ACCEPTED, "")
    assert rig.core.state == FlightState.TAKEOFF and rig.core.target_alt_m == 4.0


def test_takeoff_to_an_explicit_altitude_above_home():
    rig = Rig().armed()
    assert rig.command(TAKEOFF, 0, 0, 0, NAN, NAN, NAN, 6.0) == (ACCEPTED, "")
    assert rig.core.target_alt_m == 6.0
    assert rig.loop.run_until(lambda o: o.state == FlightState.IN_AIR, 20.0)


def test_takeoff_command_int_amsl_frame_is_converted_by_home():
    rig = Rig().armed()
    home = rig.core.home_amsl_m
    assert home == pytest.approx(488.0, abs=1.0)
    assert rig.command(TAKEOFF, 0, 0, 0, NAN, 0, 0, home + 3.0, frame=MAV.MAV_FRAME_GLOBAL_INT) == (ACCEPTED, "")
    assert rig.core.target_alt_m == pytest.approx(3.0, abs=1e-9)


def test_takeoff_command_int_relative_frame_as_given():
    rig = Rig().armed()
    frame = MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    assert rig.command(TAKEOFF, 0, 0, 0, NAN, 0, 0, 5.0, frame=frame) == (ACCEPTED, "")
    assert rig.core.target_alt_m == 5.0


def test_takeoff_amsl_before_home_is_known_denied():
    rig = Rig()
    rig.run_for(0.2)
    result = rig.command(TAKEOFF, 0, 0, 0, NAN, 0, 0, 500.0, frame=MAV.MAV_FRAME_GLOBAL_INT)
    assert result == (DENIED, "Takeoff: home altitude not known yet")


def test_takeoff_unsupported_frame_denied():
    rig = Rig().armed()
    frame = MAV.MAV_FRAME_BODY_FRD
    assert rig.command(TAKEOFF, 0, 0, 0, NAN, 0, 0, 5.0, frame=frame) == (
        DENIED,
        f"Takeoff: frame {frame} not supported for altitude",
    )
    assert rig.core.state == FlightState.ON_GROUND


def test_takeoff_not_armed_denied():
    rig = Rig().ready()
    assert rig.command(TAKEOFF, 0, 0, 0, NAN, NAN, NAN, 5.0) == (DENIED, "Takeoff: vehicle not armed")
    assert rig.core.state == FlightState.ON_GROUND


def test_takeoff_outside_guided_denied():
    rig = Rig().armed()
    assert rig.command(SET_MODE, CUSTOM, Mode.ALT_HOLD) == (ACCEPTED, "")
    assert rig.command(TAKEOFF, 0, 0, 0, NAN, NAN, NAN, 5.0) == (DENIED, "Takeoff: needs GUIDED, mode is ALT_HOLD")
    assert rig.core.state == FlightState.ON_GROUND


@pytest.mark.parametrize(
    "alt, reason",
    [
        (1e6, "Takeoff: altitude 1000000.0 m outside (0, 120] m"),
        (-5.0, "Takeoff: altitude -5.0 m outside (0, 120] m"),
        (math.inf, "Takeoff: altitude must be finite"),
    ],
)
def test_takeoff_altitude_out_of_range_denied(alt, reason):
    rig = Rig().armed()
    assert rig.command(TAKEOFF, 0, 0, 0, NAN, NAN, NAN, alt) == (DENIED, reason)
    assert rig.core.state == FlightState.ON_GROUND


def test_takeoff_while_flying_denied():
    rig = Rig().flying()
    assert rig.command(TAKEOFF, 0, 0, 0, NAN, NAN, NAN, 8.0) == (DENIED, "Takeoff: already flying")
    assert rig.core.target_alt_m == 3.0


# -- NAV_LAND and DO_SET_MODE ------------------------------------------------------------------------------
def test_land_in_the_air_starts_the_descent():
    rig = Rig().flying()
    assert rig.command(LAND) == (ACCEPTED, "")
    assert rig.core.mode == Mode.LAND and rig.core.state == FlightState.LANDING
    assert rig.loop.run_until(lambda o: not o.armed, 30.0)


def test_set_mode_without_the_custom_flag_denied():
    rig = Rig().ready()
    assert MODE_LIST == "ALT_HOLD 2, AUTO 3, GUIDED 4, LOITER 5, RTL 6, LAND 9, BRAKE 17"
    assert rig.command(SET_MODE, 0, Mode.ALT_HOLD) == (DENIED, f"Mode: only custom modes ({MODE_LIST})")
    assert rig.core.mode == Mode.GUIDED


def test_set_mode_unknown_or_not_finite_denied():
    rig = Rig().ready()
    assert rig.command(SET_MODE, CUSTOM, 77) == (DENIED, f"Mode: 77 unknown ({MODE_LIST})")
    assert rig.command(SET_MODE, CUSTOM, NAN) == (DENIED, "Mode: parameters must be finite")
    assert rig.core.mode == Mode.GUIDED


def test_set_mode_auto_denied_with_the_reason():
    rig = Rig().flying()
    assert rig.command(SET_MODE, CUSTOM, Mode.AUTO) == (DENIED, "AUTO: no mission")
    assert rig.core.mode == Mode.GUIDED


def test_return_to_launch_switches_to_rtl():
    rig = Rig().flying()
    assert rig.command(RTL) == (ACCEPTED, "")
    assert rig.core.mode == Mode.RTL and rig.core.target_alt_m == pytest.approx(15.0)  # RTL_ALT 1500 cm


def test_set_mode_in_the_air_holds_the_altitude():
    rig = Rig().flying()
    assert rig.command(SET_MODE, CUSTOM | MAV.MAV_MODE_FLAG_SAFETY_ARMED, Mode.ALT_HOLD) == (ACCEPTED, "")
    assert rig.core.mode == Mode.ALT_HOLD
    assert rig.core.target_alt_m == pytest.approx(3.0, abs=0.2)


# -- DO_CHANGE_ALTITUDE and DO_REPOSITION ------------------------------------------------------------
@pytest.mark.parametrize(
    "frame, above_home",
    [(MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT, False), (MAV.MAV_FRAME_LOCAL_NED, False), (MAV.MAV_FRAME_GLOBAL, True)],
)
def test_change_altitude_frames(frame, above_home):
    rig = Rig().flying()
    alt = 5.0 + (rig.core.home_amsl_m if above_home else 0.0)
    assert rig.command(CHANGE_ALT, alt, frame) == (ACCEPTED, "")
    assert rig.core.target_alt_m == pytest.approx(5.0, abs=1e-9)


@pytest.mark.parametrize(
    "alt, frame, reason",
    [
        (5.0, NAN, "Altitude: frame -1 not supported for altitude"),
        (5.0, MAV.MAV_FRAME_BODY_FRD, f"Altitude: frame {MAV.MAV_FRAME_BODY_FRD} not supported for altitude"),
        (math.inf, MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT, "Altitude: altitude must be finite"),
        (1e6, MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT, "altitude 1000000.0 m outside (0, 120] m"),
    ],
)
def test_change_altitude_refusals(alt, frame, reason):
    rig = Rig().flying()
    assert rig.command(CHANGE_ALT, alt, frame) == (DENIED, reason)
    assert rig.core.target_alt_m == 3.0


def test_change_altitude_needs_guided():
    rig = Rig().flying()
    assert rig.core.set_mode(Mode.ALT_HOLD).ok
    held = rig.core.target_alt_m
    result = rig.command(CHANGE_ALT, 5.0, MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT)
    assert result == (DENIED, "altitude change needs GUIDED, mode is ALT_HOLD")
    assert rig.core.target_alt_m == held


def test_change_altitude_needs_the_vehicle_in_the_air():
    rig = Rig().armed()
    result = rig.command(CHANGE_ALT, 5.0, MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT)
    assert result == (DENIED, "altitude change needs the vehicle in the air")
    assert rig.core.state == FlightState.ON_GROUND and rig.core.target_alt_m == 0.0


def test_reposition_nan_altitude_accepted_and_target_kept():
    rig = Rig().flying()
    assert rig.command(REPOSITION, -1, 0, 0, NAN, 0, 0, NAN) == (ACCEPTED, "")
    assert rig.command(REPOSITION, -1, 0, 0, NAN, 0, 0, NAN, frame=MAV.MAV_FRAME_GLOBAL_INT) == (ACCEPTED, "")
    assert rig.core.target_alt_m == 3.0


def test_reposition_command_long_altitude_is_amsl():
    rig = Rig().flying()
    assert rig.command(REPOSITION, -1, 0, 0, NAN, 0, 0, rig.core.home_amsl_m + 6.0) == (ACCEPTED, "")
    assert rig.core.target_alt_m == pytest.approx(6.0, abs=1e-9)


def test_reposition_command_int_relative_and_unsupported_frames():
    rig = Rig().flying()
    frame = MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    assert rig.command(REPOSITION, -1, 0, 0, NAN, 0, 0, 7.0, frame=frame) == (ACCEPTED, "")
    assert rig.core.target_alt_m == 7.0
    frame = MAV.MAV_FRAME_BODY_FRD
    result = rig.command(REPOSITION, -1, 0, 0, NAN, 0, 0, 4.0, frame=frame)
    assert result == (DENIED, f"Reposition: frame {frame} not supported for altitude")
    assert rig.core.target_alt_m == 7.0


# -- PREFLIGHT_CALIBRATION and PREFLIGHT_REBOOT_SHUTDOWN ---------------------------------------------
def test_calibration_baro_rezeroes_when_disarmed():
    rig = Rig().ready()
    rig.core.drain_events()
    assert rig.command(CALIBRATION, 0, 0, 1, 0, 0, 0, 0) == (ACCEPTED, "")
    assert not rig.core.status().baro_zeroed and rig.core.prearm_failures()[0] == "baro not zeroed yet"
    rig.ready()
    assert "Baro zeroed" in [t for _, t in rig.core.drain_events()]


def test_calibration_armed_denied():
    rig = Rig().armed()
    assert rig.command(CALIBRATION, 0, 0, 1, 0, 0, 0, 0) == (DENIED, "Calibration: disarm first")
    assert rig.core.status().baro_zeroed


@pytest.mark.parametrize("p", [(1, 0, 0, 0, 0, 0, 0), (0, 0, 1, 0, 1, 0, 0), (0, 0, 2, 0, 0, 0, 0)])
def test_calibration_of_other_sensors_unsupported(p):
    rig = Rig().ready()
    assert rig.command(CALIBRATION, *p) == (UNSUPPORTED, "Calibration: only the barometer (param3 = 1)")
    assert rig.core.status().baro_zeroed


def test_calibration_all_zero_accepted_without_effect():
    rig = Rig().ready()
    assert rig.command(CALIBRATION, 0, 0, 0, 0, 0, 0, 0) == (ACCEPTED, "")
    assert rig.core.status().baro_zeroed


def test_calibration_not_finite_denied():
    rig = Rig().ready()
    assert rig.command(CALIBRATION, 0, 0, 1, 0, 0, 0, NAN) == (DENIED, "Calibration: parameters must be finite")
    assert rig.core.status().baro_zeroed


@pytest.mark.parametrize("what, shutdown", [(1, False), (2, True)])
def test_reboot_or_shutdown_asked_of_the_process(what, shutdown):
    rig = Rig().ready()
    assert rig.command(REBOOT, what) == (ACCEPTED, "")
    assert rig.reboots == [shutdown]


def test_reboot_armed_denied():
    rig = Rig().armed()
    assert rig.command(REBOOT, 1) == (DENIED, "Reboot: disarm first")
    assert rig.reboots == []


def test_reboot_param1_zero_accepted_without_reboot_and_other_values_unsupported():
    rig = Rig().ready()
    assert rig.command(REBOOT, 0) == (ACCEPTED, "")
    assert rig.command(REBOOT, 3) == (UNSUPPORTED, "Reboot: param1 must be 1 (reboot) or 2 (shutdown)")
    assert rig.reboots == []


# -- dispatch ---------------------------------------------------------------------------------------
def test_unknown_command_unsupported_without_reason():
    assert Rig().command(42424, 1, 2, 3) == (UNSUPPORTED, "")


def test_a_handler_that_raises_fails_with_the_exception_name(monkeypatch):
    rig = Rig(spied=True).flying()

    def broken():
        raise RuntimeError("boom")

    monkeypatch.setattr(rig.core, "land", broken)
    assert rig.command(LAND) == (FAILED, f"command {LAND} failed: RuntimeError")
    assert rig.core.mode == Mode.GUIDED and rig.core.state == FlightState.IN_AIR


def test_a_core_result_marked_failed_is_failed_with_its_reason(monkeypatch):
    rig = Rig(spied=True).ready()
    monkeypatch.setattr(rig.core, "rezero_baro", lambda: CommandResult(False, "Calibration: busy", failed=True))
    assert rig.command(CALIBRATION, 0, 0, 1, 0, 0, 0, 0) == (FAILED, "Calibration: busy")


# -- ScriptRunner ------------------------------------------------------------------------------------
def cmd(command, *p):
    return Command(command, tuple(float(x) for x in p) + (0.0,) * (7 - len(p)), None, GCS_SYS, GCS_COMP)


def test_script_runs_each_command_at_its_vehicle_time_and_reports_it():
    rig = Rig().ready()
    t0 = rig.core.time_s
    script = [(t0 + 1.0, cmd(TAKEOFF, 0, 0, 0, NAN, NAN, NAN, 2.0)), (t0 + 0.5, cmd(ARM, 1)), (t0 + 2.0, cmd(ARM, 0))]
    runner = ScriptRunner(script, rig.commands, rig.outbox)
    for link in rig.links:
        link.take()
    runner.run(t0 + 0.49)
    assert not rig.core.armed and rig.a.take() == []
    runner.run(t0 + 0.5)
    assert rig.core.armed and rig.core.state == FlightState.ON_GROUND
    runner.run(t0 + 1.5)
    assert rig.core.state == FlightState.TAKEOFF and rig.core.target_alt_m == 2.0
    rig.run_for(0.5)
    runner.run(t0 + 2.0)  # disarm refused: the vehicle is taking off
    assert rig.core.armed and not runner
    for link in rig.links:  # every link gets every report
        assert statustexts(link.take()) == [
            (Severity.INFO, f"script cmd {ARM}: result 0"),
            (Severity.INFO, f"script cmd {TAKEOFF}: result 0"),
            (Severity.WARNING, f"script cmd {ARM}: result 2 (Disarm: vehicle in the air (use force))"),
        ]


def test_script_runs_every_command_already_due_in_time_order():
    rig = Rig().ready()
    t0 = rig.core.time_s
    script = [(t0 + 0.2, cmd(SET_MODE, CUSTOM, Mode.GUIDED)), (t0 + 0.1, cmd(SET_MODE, CUSTOM, Mode.ALT_HOLD))]
    runner = ScriptRunner(script, rig.commands, rig.outbox)
    runner.run(t0 + 5.0)
    assert rig.core.mode == Mode.GUIDED and not runner
    assert [t for _, t in rig.core.drain_events()][-2:] == ["Mode ALT_HOLD", "Mode GUIDED"]
