"""The pressure controller: ramp until contact, regulate grip force under a limit, hold, vent."""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np

from perception.force.sources import ForceEstimate


class PressureMode(enum.Enum):
    VENT = "vent"
    RAMP = "ramp"
    REGULATE = "regulate"
    HOLD = "hold"


@dataclass(frozen=True)
class PressureConfig:
    """Gains and rates of the grip-force loop."""

    ramp_rate_pa_s: float = 25e3  # pressure ramp before contact (Pa/s)
    ki_pa_per_ns: float = 12e3  # integral gain: pressure rate per newton of error (Pa / (N s))
    kp_pa_per_n: float = 2e3  # proportional gain (Pa / N)
    slew_pa_s: float = 30e3  # fastest command change while regulating (Pa/s)
    margin_sigma: float = 2.0  # the estimate plus this many sigmas must stay under the limit
    backoff_pa_s: float = 40e3  # command decrease while the margin is violated (Pa/s)
    limit_headroom: float = 0.9  # the target never exceeds this fraction of the limit


class PressureController:
    """Closed-loop grip force on a `ForceEstimate`, never above the gripper's pressure limit."""

    def __init__(self, config: PressureConfig, pressure_max_pa: float, force_limit_n: float) -> None:
        self.config = config
        self.pressure_max_pa = pressure_max_pa
        self.force_limit_n = force_limit_n
        self.mode = PressureMode.VENT
        self.target_n = 0.0
        self.command_pa = 0.0
        self._integral_pa = 0.0

    def reachable_target(self, target_n: float) -> float:
        """The grip force (N) the controller will regulate to when asked for target_n: kept under the limit."""
        return min(target_n, self.config.limit_headroom * self.force_limit_n)

    def ramp(self, target_n: float) -> None:
        """Ramp pressure until contact, then regulate to target_n (clipped by `reachable_target`)."""
        self.target_n = self.reachable_target(target_n)
        self.mode = PressureMode.RAMP

    def hold(self) -> None:
        self.mode = PressureMode.HOLD

    def vent(self) -> None:
        self.mode = PressureMode.VENT

    def update(self, estimate: ForceEstimate, dt_s: float) -> float:
        """The next pressure command (Pa) for this control tick."""
        c = self.config
        if self.mode is PressureMode.VENT or not np.isfinite(estimate.value_n):
            # A NaN estimate means nothing is known: the safe state is to vent.
            self.command_pa = 0.0
            self._integral_pa = 0.0
            return 0.0
        if self.mode is PressureMode.RAMP:
            self._integral_pa += c.ramp_rate_pa_s * dt_s
            if estimate.contact:
                self.mode = PressureMode.REGULATE
        elif self.mode is PressureMode.REGULATE:
            error = self.target_n - estimate.value_n
            step = float(np.clip(c.ki_pa_per_ns * error * dt_s, -c.slew_pa_s * dt_s, c.slew_pa_s * dt_s))
            self._integral_pa += step
        command = self._integral_pa
        if self.mode is PressureMode.REGULATE:
            command += c.kp_pa_per_n * (self.target_n - estimate.value_n)
        if estimate.value_n + c.margin_sigma * estimate.sigma_n >= self.force_limit_n:
            # Over the margin: never raise the pressure, back off until the margin is met.
            self._integral_pa = min(self._integral_pa, self.command_pa) - c.backoff_pa_s * dt_s
            command = min(command, self._integral_pa)
        self._integral_pa = float(np.clip(self._integral_pa, 0.0, self.pressure_max_pa))
        self.command_pa = float(np.clip(command, 0.0, self.pressure_max_pa))
        return self.command_pa
