"""Force, contact, slip and drop from a rigid head's own sensors: the jaws' drive and the bed's wrist sensor.

    jaws:  drive effort (current) -> low-pass -> contact: stalled with effort on the object
                                              -> slip: the jaws close past the span they settled at
                                              -> drop: the jaws close on nothing
    bed:   wrist force-torque    -> low-pass -> press force before the jam; the hanging load after it
                                              -> slip: the load falls by a share; drop: the load is gone

Neither reads the simulator's truth: `Observation.head` is what the head's sensors report.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from perception.force.observer import SlipConfig, SlipDetector
from perception.force.sources import ForceEstimate, ForceSource
from sim_cell.interface import Observation

# Below the palm in the wrist camera of a top-down head: where the held object shows (rows, cols as fractions)
HEAD_SLIP_PATCH = (0.45, 0.75, 0.3, 0.7)


@dataclass(frozen=True)
class JawSensingConfig:
    """Contact, slip and drop from the jaws' drive."""

    smoothing: float = 0.35  # low-pass weight of a new effort reading
    contact_on_n: float = 0.3  # effort above this with the jaws stalled is contact (N) ...
    contact_off_n: float = 0.12  # ... and below this it is over (N)
    stall_speed_m_s: float = 0.004  # the jaws close slower than this: stalled (m/s)
    noise_n: float = 0.05  # the drive's effort noise: the estimate's sigma (N)
    settle_s: float = 0.3  # the span is taken as reference once contact has lasted this long (s)
    slip_close_m: float = 0.0015  # the jaws closing this far past the reference: the object moved in them (m) ...
    steady_n: float = 0.02  # ... the reference taken once the drive force commanded has held within this (N) for
    # settle_s: a rising squeeze closes the span by itself
    empty_m: float = 0.003  # jaws closed to less than this hold nothing (m)
    image: SlipConfig = SlipConfig(patch=HEAD_SLIP_PATCH, down_only=True, min_response=0.1)  # the object sliding
    # down between the jaws, in the wrist image (it hangs below the palm there; its swing about the plates' axis is
    # sideways). A match under 0.1 matched nothing: the L swinging in the jaws gave matches as weak as 0.02 whose
    # "shift" read 2 to 10 px down (0.07 at one of two false slips in the pick-top default, the object 0.5 mm from
    # where it sat); 0.3 missed 2 of the slip bench's 10 slips, 0.15 one, 0.1 none
    touchdown_rise_n: float = 1.5  # the wrist sensor rising this far over the load it carried: the object is set down (N)
    carried_tau_s: float = 0.5  # ... the carried load being the wrist reading averaged over this time (s)
    bump_n: float = 3.0  # the wrist sensor pushed this far over what it carries: the jaws, or what they hold, came down
    # on something (N); the head's and the object's inertia read under 1.5 N as the arm speeds up and slows down


class JawEffortPipeline:
    """The jaws' force estimate, one per tick."""

    name = "jaw-effort"

    def __init__(self, config: JawSensingConfig | None = None) -> None:
        self.config = config or JawSensingConfig()
        self._value = 0.0
        self._contact = False
        self._moved = False  # the jaws have closed since the grip command began
        self._wrist = 0.0  # the wrist sensor, smoothed (N)
        self._carried_n: float | None = None  # the load it carries while holding (N)
        self._stamp_s = 0.0
        self._command = 0.0  # the drive force last commanded (N)
        self._since: float | None = None
        self._reference_m: float | None = None
        self.image_slip = SlipDetector(self.config.image)

    def update(self, obs: Observation, command: float) -> ForceEstimate:
        c, r = self.config, obs.head
        if r is None:
            return ForceEstimate(float("nan"), np.inf, False, obs.stamp_s, fault="no jaw reading")
        self._value += c.smoothing * (r.effort_n - self._value)
        closing = command > 0.0
        self._moved = closing and (self._moved or r.speed_m_s > c.stall_speed_m_s)  # a stall counts once they closed
        stalled = abs(r.speed_m_s) < c.stall_speed_m_s
        holding = r.opening_m > c.empty_m
        if self._contact:
            self._contact = holding and self._value > c.contact_off_n
        else:
            self._contact = self._moved and holding and stalled and self._value > c.contact_on_n
        if abs(command - self._command) > c.steady_n:  # a squeeze that changes closes the span by itself: settle anew
            self._since = self._reference_m = None
        self._command = command
        slip = self._slip(r.opening_m, obs.stamp_s)
        seen = self.image_slip.update(obs.wrist.rgb if obs.wrist is not None else None, self._contact, obs.stamp_s)
        self._wrist += c.smoothing * (r.wrist_force_n - self._wrist)
        if not self._contact:
            self._carried_n = None
        elif self._carried_n is None:
            self._carried_n = self._wrist
        else:  # the load the held object puts on the wrist (negative: hanging), averaged over the arm's speeding up
            # and slowing down; a touchdown is a rise above it, faster than it follows
            dt = obs.stamp_s - self._stamp_s
            self._carried_n += min(1.0, max(dt, 0.0) / c.carried_tau_s) * (self._wrist - self._carried_n)
        self._stamp_s = obs.stamp_s
        touchdown = self._carried_n is not None and self._wrist > self._carried_n + c.touchdown_rise_n
        bump = self._wrist > (self._carried_n if self._carried_n is not None else 0.0) + c.bump_n and not (
            closing and self._carried_n is None)  # pushed on something: open, or while carrying (not while gripping)
        return ForceEstimate(self._value, c.noise_n**2, self._contact, obs.stamp_s, raw_n=r.effort_n, slip=slip or seen,
                             touchdown=touchdown, bump=bump)

    def _slip(self, opening_m: float, now: float) -> bool:
        c = self.config
        if not self._contact:
            self._since = self._reference_m = None
            return False
        self._since = now if self._since is None else self._since
        if now - self._since < c.settle_s:
            return False
        if self._reference_m is None:
            self._reference_m = opening_m
            return False
        if opening_m < self._reference_m - c.slip_close_m:
            self._reference_m = opening_m
            return True
        return False


@dataclass(frozen=True)
class WristSensingConfig:
    """The bed's press, contact, slip and drop from the wrist force-torque sensor."""

    smoothing: float = 0.3  # low-pass weight of a new reading
    noise_n: float = 0.02  # the sensor's noise: the estimate's sigma (N)
    press_on_n: float = 0.5  # a push above this is contact with the object (N)
    load_on_n: float = 0.06  # a hanging load above this: the object is on the bed (N)
    holdover_s: float = 0.5  # contact outlasts its evidence this long: pressing turns into hanging through zero (s)
    slip_share: float = 0.4  # the hanging load falling by this share of its peak at once: slip ...
    slip_drop_n: float = 1.0  # ... and by more than this (N): the head's own inertia (0.94 kg) moves the reading by
    # up to 0.8 N as the arm speeds up and slows down, which a light object's load cannot be told from
    bump_n: float = 3.0  # a push above this (and two of the reading's sigmas) before the press begins: the bed came
    # down on something (N); the wrist sensor's sigma is 0.02 N, an image estimate's several newtons (no false bumps)
    image: SlipConfig = SlipConfig(patch=HEAD_SLIP_PATCH, down_only=True)  # the object sliding down out of the bed,
    # in the wrist image


class WristForcePipeline:
    """The bed's force estimate: the press (positive) before and while jamming, the hanging load (negative) after."""

    name = "wrist-ft"

    def __init__(self, config: WristSensingConfig | None = None, head_mass_kg: float = 0.0,
                 press: ForceSource | None = None) -> None:
        self.config = config or WristSensingConfig()
        self.head_mass_kg = head_mass_kg  # the head's own inertia in the reading, taken out with the arm's acceleration
        self.press = press  # where the push on the fluid bed is read from, if not the wrist sensor (the `lstm` source:
        # the pins' shape in the wrist camera); the load carried once jammed is the wrist sensor's either way
        self.name = "wrist-ft" if press is None else press.name
        self._value = 0.0
        self._evidence_s: float | None = None
        self._peak_load_n = 0.0
        self._heights: deque[tuple[float, float]] = deque(maxlen=3)  # the tool's last (stamp, height), from the encoders
        self._readings: deque[float] = deque(maxlen=2)  # ... and the wrist sensor's last two readings (N)
        self.image_slip = SlipDetector(self.config.image)

    def _without_inertia(self, obs: Observation, reading_n: float) -> float:
        """The last tick's reading less what the head's inertia put in it (N): its acceleration then is the second
        difference of the tool's height around it (so the estimate is one tick, 1/60 s, behind the sensor)."""
        self._heights.append((obs.stamp_s, obs.tcp_pose.position[2]))
        self._readings.append(reading_n)
        if len(self._heights) < 3:
            return reading_n
        (t0, z0), (t1, z1), (t2, z2) = self._heights
        if min(t1 - t0, t2 - t1) <= 0.0:
            return reading_n
        acceleration = ((z2 - z1) / (t2 - t1) - (z1 - z0) / (t1 - t0)) / ((t2 - t0) / 2)
        return self._readings[0] + self.head_mass_kg * float(acceleration)

    def update(self, obs: Observation, command: float) -> ForceEstimate:
        c, r = self.config, obs.head
        if r is None:
            return ForceEstimate(float("nan"), np.inf, False, obs.stamp_s, fault="no wrist reading")
        # the arm speeding the head up pulls its mount as a hanging load would: 0.8 N on the bed's 0.94 kg, which
        # kept a lost object's contact alive through the lift
        reading = self._without_inertia(obs, r.wrist_force_n)
        jammed = command > 0.0
        raw, variance = r.wrist_force_n, c.noise_n**2
        if self.press is not None:
            pressed = self.press.update(obs)  # fed every frame, so that its window spans the press
            if not jammed:
                reading, raw, variance = pressed.value_n, pressed.value_n, pressed.variance_n2
        self._value += c.smoothing * (reading - self._value)
        load = -self._value
        seen = self._value > c.press_on_n or (jammed and load > c.load_on_n)
        if seen:
            self._evidence_s = obs.stamp_s
        contact = self._evidence_s is not None and obs.stamp_s - self._evidence_s <= c.holdover_s
        slip = False
        if jammed and load > c.load_on_n:
            if load < (1.0 - c.slip_share) * self._peak_load_n and self._peak_load_n - load > c.slip_drop_n:
                slip, self._peak_load_n = True, load
            self._peak_load_n = max(self._peak_load_n, load)
        if not jammed:
            self._peak_load_n = 0.0
        holding = jammed and contact
        seen = self.image_slip.update(obs.wrist.rgb if obs.wrist is not None else None, holding, obs.stamp_s)
        return ForceEstimate(self._value, variance, contact, obs.stamp_s, raw_n=raw, slip=slip or seen,
                             bump=not jammed and self._value > c.bump_n + 2.0 * float(np.sqrt(variance)))
