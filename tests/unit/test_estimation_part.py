"""The estimation part alone (autopilot.core.estimation), held to the flight core as it was before the parts.

``OLD_CORE_DIGEST`` was recorded from the tree before the restructure (``FlightCore`` with its mixins, commit
a5285d6): the sha256 of every tick's estimate, barometer fusion status, barometric altitude, freshness and fusion
status in the seeded flight of :func:`flight` (GPS, rangefinder, wind, the barometer failing for 4 s in flight, a
landing). The test flies the same seeded flight with today's core only to capture what reached the estimator each
tick (the sensor inputs, and from the public API the command applied, the landed state and the baro failsafe),
then replays those inputs through a fresh :class:`Estimation` on its own and hashes its records the same way. What
it compares: the part driven only by its explicit arguments reproduces the old core's estimation tick by tick, bit
for bit. What it does not: anything downstream of the estimate (the golden flights cover that).
"""

import hashlib
import math

import pytest

from autopilot.core.disturbance import LAND_HOLD_M
from autopilot.core.estimation import Estimation
from autopilot.core.events import Events
from autopilot.core.model import VehicleModel
from autopilot.core.params import ParamSet
from autopilot.core.records import CoreInputs, Failsafe, FlightState, RangeReading
from sim_bridge.batch.closed_loop import ClosedLoop, CoreView
from sim_bridge.plant.baro import isa_pressure_hpa
from sim_bridge.plant.battery import BatteryConfig
from sim_bridge.plant.gps import GpsConfig
from sim_bridge.plant.rangefinder import RangefinderConfig
from sim_bridge.plant.wind import WindConfig
from tests.closed_loop.golden import canon

pytestmark = pytest.mark.unit

FUSION = {"ALT_SRC_GPS": 1.0, "ALT_SRC_RNG": 1.0}
OLD_CORE_DIGEST = "4bd419bc70003268faa84208d902a64dffb2eeb8ea92051629af94f6fc61504d"


def flight(record=None) -> list:
    cl = ClosedLoop(ParamSet(FUSION), seed=5, gps=GpsConfig(), rangefinder=RangefinderConfig(),
                    battery=BatteryConfig(), wind=WindConfig(sigma_mps=0.5))  # fmt: skip
    core = cl.core
    outs = []
    for k in range(int(round(60.0 / cl.dt_s))):
        t = k * cl.dt_s
        cl.baro.failed = 20.0 <= t < 24.0
        if abs(t - 3.0) < 1e-9:
            core.arm()
        if abs(t - 3.5) < 1e-9:
            core.takeoff(8.0)
        if abs(t - 30.0) < 1e-9:
            core.land()
        if record is not None:
            record(cl)
        outs.append(cl.tick())
    return outs


def test_the_part_alone_reproduces_the_old_cores_estimates_tick_by_tick():
    seen: list[tuple] = []  # per tick, before the step: u applied, landed, baro failsafe on
    inputs: list[tuple] = []

    def record(cl):
        core = cl.core
        seen.append((core.u, core.state == FlightState.ON_GROUND, bool(core.failsafes & Failsafe.BARO)))
        if not isinstance(core, CoreView):
            step = core.step

            def recording_step(inp, dt_s):
                inputs.append((inp, dt_s))
                return step(inp, dt_s)

            cl.core = CoreView(core)
            cl.core.step = recording_step

    outs = flight(record)
    # The flight did what it is for: the barometer went stale in the air, GPS and rangefinder fused, it landed.
    assert any(not o.baro_fresh and o.armed for o in outs) and not outs[-1].armed
    assert outs[-1].fusion is not None and outs[-1].fusion.gps.fused > 0 and outs[-1].fusion.rng.fused > 0
    params = ParamSet(FUSION)
    model = VehicleModel.from_params(params)
    part = Estimation(Events(), params, model)
    digest = hashlib.sha256()
    for (inp, dt_s), (u, on_ground, baro_lost), out in zip(inputs, seen, outs, strict=True):
        e = part.update(inp, dt_s, u, on_ground, baro_lost)
        assert len(e) == len(type(e)._fields) and e == type(e)(*e)  # built with new_record: every field
        buf: list[bytes] = []
        for value in (e.estimate, e.status, e.baro_alt_m, e.baro_fresh, e.fusion):
            canon(value, buf)
        digest.update(b"".join(buf))
        # The observer's stage as the core runs it, from what the core decided this tick (its outputs).
        if not out.armed or out.state == FlightState.ON_GROUND:
            part.disturbance_reset()
        else:
            hold = e.ground_held or (out.state == FlightState.LANDING and e.estimate.alt_m < LAND_HOLD_M)
            z = e.baro_alt_m if e.status is not None and e.status.accepted else math.nan
            part.disturbance(hold, e.estimate.climb_mps, z, model.thrust_n(u), dt_s)
    assert digest.hexdigest() == OLD_CORE_DIGEST


def test_a_rangefinder_reset_and_the_barometer_back_are_returned_for_the_reference():
    events = Events()
    params = ParamSet(FUSION)
    part = Estimation(events, params, VehicleModel.from_params(params))
    p0 = isa_pressure_hpa(100.0)
    for k in range(300):
        e = part.update(CoreInputs(k * 0.01, p0), 0.01, 0.9, True, 0)
    assert e.converged and e.baro_zeroed and abs(e.estimate.alt_m) < 0.1
    e = part.update(CoreInputs(3.0, p0, rng=RangeReading(5.0, 0.1, 10.0)), 0.01, 0.9, False, 0)
    assert e.height_step_m == pytest.approx(5.0 - params["ALT_RNG_GNDCLR"], abs=0.2)  # from about 0 m
    assert "height reset" in events.drain()[-1][1]
    e = part.update(CoreInputs(3.01, p0), 0.01, 0.9, False, Failsafe.BARO)
    assert e.reset_to is not None and e.reset_to[0] == e.baro_alt_m
    assert "Baro recovered: estimator reset" in [t for _s, t in events.drain()]
