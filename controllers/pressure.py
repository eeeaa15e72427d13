"""The pressure controller: ramp until contact, regulate grip force under a limit, hold, vent."""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np

from perception.force.sources import ForceEstimate
from sim_cell.bounds import Fraction, NonNegative, Positive, PositiveFraction


class PressureMode(enum.Enum):
    VENT = "vent"
    RAMP = "ramp"
    REGULATE = "regulate"
    HOLD = "hold"


@dataclass(frozen=True)
class PressureConfig:
    """Gains and rates of the grip-force loop."""

    ramp_rate_pa_s: Positive = 25e3  # pressure ramp before contact while the fingers only unfold (Pa/s)
    touch_from_frac: Fraction = 0.25  # above this fraction of the gripper's pressure limit the fingers bend and may touch
    touch_rate_pa_s_per_n: Positive = 12e3  # ... then the ramp slows to this much per newton of force limit (Pa/(s N)):
    # the fingers meet the object slower, so the impact stays under a low limit
    touch_rate_min_pa_s: Positive = 4e3  # the slowest touch ramp (Pa/s)
    ki_pa_per_ns: NonNegative = 12e3  # integral gain: pressure rate per newton of error (Pa / (N s))
    kp_pa_per_n: NonNegative = 2e3  # proportional gain (Pa / N)
    slew_pa_s: Positive = 30e3  # fastest command change while regulating (Pa/s)
    margin_sigma: NonNegative = 2.0  # the estimate plus this many sigmas must stay under the limit
    backoff_pa_s: Positive = 40e3  # command decrease while the margin is violated (Pa/s)
    limit_headroom: PositiveFraction = 0.75  # the target never exceeds this fraction of the limit: a declared break
    # force is known to about +-20 % (the real world's spread, sim_cell/realism.py), and the slips a soft grip answers
    # (the object turning between the fingers as it is lifted) raised targets to 0.9 of it, where a muffin broke
    # (2.40 N of 2.5) and the sponge reached 4.4 N of 5 on the real-world fragile bench
    slip_raise: Fraction = 0.25  # each slip raises the target by this fraction of the limit, up to the headroom


class ForceTarget:
    """A grip-force target under a limit: ramp to it, hold, vent, raise it after a slip, keep a margin.

    Subclasses set `config` (with `margin_sigma`, `slip_raise`), `force_limit_n`, `mode`, `target_n`, `slips`,
    `ceiling_n` and say how far a target can go (`reachable_target`)."""

    def margin_n(self, estimate: ForceEstimate) -> float:
        """How far under the limit the estimate must stay (N): `margin_sigma` of its sigmas."""
        return self.config.margin_sigma * estimate.sigma_n

    def _over_margin(self, estimate: ForceEstimate) -> bool:
        return estimate.value_n + self.margin_n(estimate) >= self.force_limit_n

    @property
    def effective_target_n(self) -> float:
        """The force (N) regulated to now: the target, under the margin's ceiling."""
        return min(self.target_n, self.ceiling_n)

    def reachable_target(self, target_n: float) -> float:
        """The grip force (N) the controller will regulate to when asked for target_n: kept under the limit."""
        return min(target_n, self.config.limit_headroom * self.force_limit_n)

    def ramp(self, target_n: float) -> None:
        """Close until contact, then regulate to target_n (clipped by `reachable_target`)."""
        self.target_n = self.reachable_target(target_n)
        self.mode = PressureMode.RAMP

    def hold(self) -> None:
        self.mode = PressureMode.HOLD

    def vent(self) -> None:
        self.mode = PressureMode.VENT

    def on_slip(self) -> bool:
        """Raise the target after a slip, within the headroom under the limit; False if it is already at the top."""
        top = self.reachable_target(np.inf)
        if self.target_n >= top - 1e-9:
            return False
        self.target_n = min(self.target_n + self.config.slip_raise * self.force_limit_n, top)
        self.slips += 1
        self.mode = PressureMode.REGULATE
        return True


class PressureController(ForceTarget):
    """Closed-loop grip force on a `ForceEstimate`, never above the gripper's pressure limit."""

    def __init__(self, config: PressureConfig, pressure_max_pa: float, force_limit_n: float) -> None:
        self.config = config
        self.pressure_max_pa = pressure_max_pa
        self.force_limit_n = force_limit_n
        self.mode = PressureMode.VENT
        self.target_n = 0.0
        self.command_pa = 0.0
        self.safe_pa = 0.0  # the last command given while the estimate was trusted and within the margin (Pa)
        self.slips = 0
        self.margin_held_s = 0.0  # time the margin has held the pressure back (s)
        self.ceiling_n = np.inf  # the grip state machine's cap on the target: the limit less the estimate's margin (N)
        self._integral_pa = 0.0

    def update(self, estimate: ForceEstimate, dt_s: float, measured_pa: float | None = None) -> float:
        """The next pressure command (Pa) for this control tick.

        A NaN estimate vents; a sensing fault holds the last safe command; an open-loop estimate
        names its own pressure, which is ramped to and held."""
        if self.mode is PressureMode.VENT or not np.isfinite(estimate.value_n):
            self.command_pa = self._integral_pa = 0.0  # nothing is known, or the grip is over: vent
            return 0.0
        if estimate.fault is not None:
            self.command_pa = self._integral_pa = min(self.command_pa, self.safe_pa)  # never raise on a bad sensor
            return self.command_pa
        if estimate.pressure_pa is not None:
            return self._open_loop(estimate.pressure_pa, dt_s)
        command = self._closed_loop(estimate, dt_s, measured_pa)
        self._integral_pa = float(np.clip(self._integral_pa, 0.0, self.pressure_max_pa))
        self.command_pa = float(np.clip(command, 0.0, self.pressure_max_pa))
        if not self._over_margin(estimate):
            self.safe_pa = self.command_pa
        return self.command_pa

    def _ramp_rate(self) -> float:
        c = self.config
        if self._integral_pa < c.touch_from_frac * self.pressure_max_pa:
            return c.ramp_rate_pa_s
        return float(np.clip(c.touch_rate_pa_s_per_n * self.force_limit_n, c.touch_rate_min_pa_s, c.ramp_rate_pa_s))

    def _closed_loop(self, estimate: ForceEstimate, dt_s: float, measured_pa: float | None) -> float:
        c = self.config
        if self.mode is PressureMode.RAMP:
            self._integral_pa += self._ramp_rate() * dt_s
            if estimate.contact:
                self.mode = PressureMode.REGULATE
                if measured_pa is not None:  # drop the regulator's lead: start from what the pouches hold
                    self._integral_pa = min(self._integral_pa, measured_pa)
        elif self.mode is PressureMode.REGULATE:
            error = self.effective_target_n - estimate.value_n
            step = float(np.clip(c.ki_pa_per_ns * error * dt_s, -c.slew_pa_s * dt_s, c.slew_pa_s * dt_s))
            self._integral_pa += step
        command = self._integral_pa
        if self.mode is PressureMode.REGULATE:
            command += c.kp_pa_per_n * (self.effective_target_n - estimate.value_n)
        if self._over_margin(estimate):
            # Over the margin: never raise the pressure, back off until the margin is met.
            self.margin_held_s += dt_s
            self._integral_pa = min(self._integral_pa, self.command_pa) - c.backoff_pa_s * dt_s
            command = min(command, self._integral_pa)
        return command

    def _open_loop(self, schedule_pa: float, dt_s: float) -> float:
        """Ramp to the scheduled pressure and hold it: a gripper without force feedback."""
        step = self.config.ramp_rate_pa_s * dt_s
        self.command_pa = float(np.clip(min(self.command_pa + step, schedule_pa), 0.0, self.pressure_max_pa))
        self._integral_pa = self.safe_pa = self.command_pa
        return self.command_pa
