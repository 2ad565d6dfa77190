"""Battery model: a LiPo pack drained by the electrical power of the thrust.

Power (momentum theory, ideal hover of an actuator disk; Leishman, *Principles of Helicopter Aerodynamics*,
ch. 2): the induced power of thrust T over a total rotor disk area A (four rotors, each carrying T/4, sum to the
same expression with A the sum of their disks) is

    P_mech = T^1.5 / sqrt(2·ρ·A)
    P_elec = P_mech / η + P_avionics

where η lumps the rotors' figure of merit, the motors and the ESCs. Current: the pack is an open-circuit voltage
OCV(SoC) behind an internal resistance R, so P_elec = (OCV − I·R)·I, whose smaller root is
I = 2·P / (OCV + sqrt(OCV² − 4·R·P)) (the form without a division by R). Terminal voltage V = OCV − I·R.
Consumed charge is ∫I dt on sim time (1 mAh = 3.6 A·s).

Defaults (a 2.5 kg quad on 12-inch rotors and a 4S 5000 mAh pack): A = 4·π·(0.1524 m)² = 0.292 m²,
ρ = 1.225 kg/m³ (ISA sea level), η = 0.55 (figure of merit 0.7 × motor and ESC 0.8), avionics 5 W, R = 6 mΩ
per cell. At hover (T = 24.5 N) P_mech = 143 W, P_elec = 266 W: about 18 A from a pack near 15 V, 9.4 g of
mass per watt, what such quads measure. The OCV curve is a LiPo cell's resting voltage against state of
charge, 4.20 V full to 3.30 V empty (piecewise linear between the points of ``OCV_CELL_V``).

Per tick the pack integrates (a power, a square root, a few products); the OCV is looked up again only when the
sim reports the battery (the state of charge moves by a small fraction of a percent between reports). The model
has no noise and the thrust does not sag with the voltage (the plant's thrust is k_u·u² whatever the pack).
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass
from typing import NamedTuple

AIR_DENSITY_KGPM3 = 1.225

# LiPo cell open-circuit voltage (V) against state of charge (0 empty … 1 full).
OCV_SOC = (0.0, 0.05, 0.10, 0.20, 0.40, 0.60, 0.80, 0.90, 1.0)
OCV_CELL_V = (3.30, 3.55, 3.68, 3.74, 3.80, 3.87, 3.98, 4.08, 4.20)


def ocv_cell_v(soc: float) -> float:
    """Open-circuit voltage of one cell at state of charge ``soc`` (clamped to [0, 1])."""
    if soc <= 0.0:
        return OCV_CELL_V[0]
    if soc >= 1.0:
        return OCV_CELL_V[-1]
    i = bisect.bisect_right(OCV_SOC, soc)
    s0, s1 = OCV_SOC[i - 1], OCV_SOC[i]
    v0, v1 = OCV_CELL_V[i - 1], OCV_CELL_V[i]
    return v0 + (v1 - v0) * (soc - s0) / (s1 - s0)


@dataclass(frozen=True)
class BatteryConfig:
    """``capacity_mah`` and ``cells`` (in series) of the pack; ``r_cell_ohm``: internal resistance per cell;
    ``rotor_area_m2``: total disk area of the rotors; ``efficiency``: η; ``avionics_w``: constant draw."""

    capacity_mah: float = 5000.0
    cells: int = 4
    r_cell_ohm: float = 0.006
    rotor_area_m2: float = 4.0 * math.pi * 0.1524**2
    efficiency: float = 0.55
    avionics_w: float = 5.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.capacity_mah) and self.capacity_mah > 0.0):
            raise ValueError(f"BatteryConfig.capacity_mah must be > 0, got {self.capacity_mah!r}")
        if not 1 <= self.cells <= 14:
            raise ValueError(f"BatteryConfig.cells must be 1..14, got {self.cells!r}")
        for name in ("r_cell_ohm", "avionics_w"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise ValueError(f"BatteryConfig.{name} must be finite and >= 0, got {v!r}")
        if not (math.isfinite(self.rotor_area_m2) and self.rotor_area_m2 > 0.0):
            raise ValueError(f"BatteryConfig.rotor_area_m2 must be > 0, got {self.rotor_area_m2!r}")
        if not (math.isfinite(self.efficiency) and 0.0 < self.efficiency <= 1.0):
            raise ValueError(f"BatteryConfig.efficiency must be in (0, 1], got {self.efficiency!r}")

    def electrical_power_w(self, thrust_n: float) -> float:
        """P_elec for a total thrust ``thrust_n`` (N)."""
        t = max(thrust_n, 0.0)
        return t**1.5 / math.sqrt(2.0 * AIR_DENSITY_KGPM3 * self.rotor_area_m2) / self.efficiency + self.avionics_w


class BatterySample(NamedTuple):
    """What the sim reports: terminal voltage (V), current (A), consumed charge (mAh), state of charge (0..1)."""

    voltage_v: float
    current_a: float
    consumed_mah: float
    soc: float


class Battery:
    """``step(thrust_n, dt_s)`` every tick (the thrust held over the tick, as the plant holds u); ``read()`` when
    a report is due."""

    def __init__(self, config: BatteryConfig | None = None) -> None:
        c = self.config = config or BatteryConfig()
        self._k_w = 1.0 / (math.sqrt(2.0 * AIR_DENSITY_KGPM3 * c.rotor_area_m2) * c.efficiency)  # W per N^1.5
        self._r_ohm = c.r_cell_ohm * c.cells
        self._4r_ohm = 4.0 * self._r_ohm
        self._avionics_w = c.avionics_w
        self._charge_as = c.capacity_mah * 3.6  # full charge, A·s
        self.consumed_as = 0.0
        self.current_a = 0.0
        self.ocv_v = ocv_cell_v(1.0) * c.cells

    def step(self, thrust_n: float, dt_s: float) -> None:
        p = self._avionics_w
        if thrust_n > 0.0:
            p += self._k_w * thrust_n * math.sqrt(thrust_n)  # T^1.5
        ocv = self.ocv_v
        disc = ocv * ocv - self._4r_ohm * p
        # Beyond the pack's maximum power (disc < 0) it delivers what it can: the current at OCV / 2R.
        i = 2.0 * p / (ocv + math.sqrt(disc)) if disc > 0.0 else 2.0 * ocv / self._4r_ohm
        self.current_a = i
        self.consumed_as += i * dt_s

    @property
    def consumed_mah(self) -> float:
        return self.consumed_as / 3.6

    @property
    def soc(self) -> float:
        return max(0.0, 1.0 - self.consumed_as / self._charge_as)

    def read(self) -> BatterySample:
        """The report for now (the voltage the last tick's current was drawn at, so P = V·I holds); refreshes the
        OCV for the ticks that follow."""
        soc = self.soc
        sample = BatterySample(self.ocv_v - self.current_a * self._r_ohm, self.current_a, self.consumed_mah, soc)
        self.ocv_v = ocv_cell_v(soc) * self.config.cells
        return sample
