"""The pressure regulator between a pressure command and the pouches."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim_cell.bounds import NonNegative, Positive, Seconds


@dataclass(frozen=True)
class RegulatorConfig:
    """A proportional pressure regulator (e.g. an SMC ITV1050) and its sensor."""

    time_constant_s: Seconds = 0.08  # first-order lag of the delivered pressure (s)
    rate_limit_pa_per_s: Positive = 150e3  # fastest change of the delivered pressure (Pa/s)
    sensor_noise_pa: NonNegative = 200.0  # standard deviation of the pressure sensor (Pa)


class PressureRegulator:
    """First-order lag with a rate limit, clamped to 0..P_max, and a noisy sensor."""

    def __init__(self, config: RegulatorConfig, pressure_max_pa: float, rng: np.random.Generator) -> None:
        self.config = config
        self.pressure_max_pa = pressure_max_pa
        self._rng = rng
        self.pressure_pa = 0.0  # delivered pressure (Pa)
        self.command_pa = 0.0  # last command, after clamping (Pa)

    def command(self, pressure_pa: float) -> None:
        """Set the commanded pressure; anything outside 0..P_max (or NaN) is clamped."""
        if not np.isfinite(pressure_pa):
            pressure_pa = 0.0
        self.command_pa = float(np.clip(pressure_pa, 0.0, self.pressure_max_pa))

    def step(self, dt_s: float) -> float:
        """Advance the delivered pressure by dt_s; returns it (Pa)."""
        c = self.config
        wanted = (self.command_pa - self.pressure_pa) * min(dt_s / c.time_constant_s, 1.0)
        limit = c.rate_limit_pa_per_s * dt_s
        self.pressure_pa = float(np.clip(self.pressure_pa + np.clip(wanted, -limit, limit), 0.0, self.pressure_max_pa))
        return self.pressure_pa

    def measure(self) -> float:
        """The sensor's reading of the delivered pressure (Pa)."""
        return self.pressure_pa + float(self._rng.normal(0.0, self.config.sensor_noise_pa))
