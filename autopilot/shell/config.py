"""The autopilot process's configuration, as the CLI builds it from its options (:mod:`.cli`)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from autopilot.wire.instance import BASE_SIM_PORT

from .clock_hold import DEFAULT_TIMEOUT_S
from .identity import DEFAULT_IDENTITY, Identity
from .links import Endpoint


@dataclass
class VehicleConfig:
    instance: int = 0
    sysid: int = 1
    rate_hz: float = 100.0
    realtime: bool = False
    sim_host: str = "127.0.0.1"
    sim_port: int = BASE_SIM_PORT
    gcs: list[Endpoint] = field(default_factory=list)
    log_dir: Path | None = Path("logs")
    state_dir: Path | None = None
    run_for_s: float | None = None  # wall seconds, for benchmarks and tests
    script: list = field(default_factory=list)  # [(vehicle_time_s, Command)], see cli.parse_script
    signing_key: Path | None = None  # MAVLink 2 signing key file (GCS links)
    spin_us: int = 0  # lockstep: busy-wait this long for the next frame; realtime: at most this long before each
    # deadline (0 = never)
    identity: Identity = DEFAULT_IDENTITY  # who the vehicle says it is to ground stations (DESIGN.md section 5)
    gcs_sync: list[Endpoint] = field(default_factory=list)  # --gcs-sync: UDP endpoints whose client holds the clock
    gcs_sync_timeout_s: float = DEFAULT_TIMEOUT_S  # wall: how long a client that takes nothing holds it (0: never)
    params: dict = field(default_factory=dict)  # --param NAME=VALUE: set at start, over params.json, not saved

    @property
    def spins_in_lockstep(self) -> bool:
        """A lockstep autopilot that busy-waits for its sim (it meets a local sim in shared memory)."""
        return self.spin_us > 0 and not self.realtime
