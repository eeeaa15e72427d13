"""Force sources: anything that turns observations into a grip-force estimate.

Every source gives a `ForceEstimate` each control tick: a value, a variance, a contact
flag and the time of the measurement it rests on, so a consumer can tell a fresh
camera-rate estimate from a held one.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, replace
from typing import Protocol

import numpy as np

from sim_cell.interface import Observation


@dataclass(frozen=True)
class ForceEstimate:
    """A grip-force estimate (N) with its variance (N^2)."""

    value_n: float
    variance_n2: float
    contact: bool
    stamp_s: float  # sim time of the measurement behind it (s)
    keypoints_uv: np.ndarray | None = None  # joints found in that wrist frame, (K, 2) fractions of width, height
    raw_n: float = float("nan")  # the estimator's own value before the force observer filtered it (N)
    physics_n: float = float("nan")  # the grip force the fitted joint angles give through the spring law (N), fused
    # or not (`perception.force.physics`); nan without keypoints
    slip: bool = False  # the object moved against the fingers since the last frame
    fault: str | None = None  # a sensing fault the estimate cannot be trusted through ("camera frames missing", ...)
    pressure_pa: float | None = None  # an open-loop source sets the pressure itself (Pa); None: feedback
    keypoint_spread: float | None = None  # how diffuse the joint network's heat maps were (fraction of the image)
    keypoint_spreads: np.ndarray | None = None  # ... each keypoint's (K,): a diffuse one did not see its marker
    keypoint_spread_max: float | None = None  # the median spread above which this design's network sees no joints
    # (measured on held-out frames); None: the monitor's configured level
    touchdown: bool = False  # the gripper's own sensors feel the held object meet something (the table) from below
    bump: bool = False  # a top-down head's wrist sensor feels it push on something while it holds nothing: a collision
    contact_variance_n2: float | None = None  # the variance to hold to whenever the fingers are in contact (N^2),
    # whatever the value reads: a learned estimate that reads low on a held object is not more certain for it
    in_view: bool | None = None  # the wrist image still shows the held object between the fingers (the contact's first
    # reference patch, `SlipDetector.in_view`); None: cannot tell (no reference yet, a doubtful or faulty frame)
    sunk_m: float | None = None  # how far the held object hangs lower in the fingers than when first gripped, by the
    # wrist image (`SlipDetector.sunk_px` at the fingers' middle) (m); None: cannot tell (no image, no grip yet, or a
    # slip the image could not follow)
    jitter_variance_n2: float | None = None  # the share of variance_n2 that changes from frame to frame (N^2): what
    # the Kalman filter weighs the frame by; the rest is a bias that lasts the grasp, which averaging frames cannot
    # remove and the reported variance keeps (the observer's floor). None: all of it

    @property
    def sigma_n(self) -> float:
        return float(np.sqrt(self.variance_n2))


HISTORY_TICKS = 32  # how many control ticks back a late camera frame is paired with its own readings and fused at
# its own tick (half a second at 60 Hz); an older one is taken as of now


class Recent:
    """The last few observations: what the sensors read when a camera frame was taken, for a frame that reaches the
    estimator a camera period later (the loop's cameras deliver so)."""

    def __init__(self, size: int = HISTORY_TICKS) -> None:
        self._obs: deque[Observation] = deque(maxlen=size)  # newest last

    def add(self, obs: Observation) -> None:
        self._obs.append(obs)

    def at_frame(self, obs: Observation) -> Observation:
        """The observation of the tick obs's wrist frame was taken at, with that frame; obs itself when the frame is
        of its own tick, or when that tick is no longer kept."""
        if obs.wrist is None or obs.wrist.stamp_s >= obs.stamp_s:
            return obs
        then = next((o for o in reversed(self._obs) if abs(o.stamp_s - obs.wrist.stamp_s) < 1e-9), None)
        return obs if then is None else replace(then, wrist=obs.wrist)


class ForceSource(Protocol):
    """Gives a force estimate for each observation."""

    name: str

    def update(self, obs: Observation) -> ForceEstimate: ...


@dataclass(frozen=True)
class ContactHysteresis:
    """Contact is declared above `on_n` and cleared below `off_n`."""

    on_n: float = 0.10  # (N)
    off_n: float = 0.04  # (N)

    def next(self, previous: bool, force_n: float) -> bool:
        return force_n > (self.off_n if previous else self.on_n)


class OracleForceSource:
    """The object's load cell: the true grip force plus the load cell's own noise."""

    name = "oracle"

    def __init__(self, noise_n: float = 0.01, seed: int = 0, contact: ContactHysteresis | None = None) -> None:
        self.noise_n = noise_n  # load-cell noise standard deviation (N)
        self._rng = np.random.default_rng(seed + 7919)
        self._contact_rule = contact or ContactHysteresis()
        self._contact = False

    def update(self, obs: Observation) -> ForceEstimate:
        value = obs.load_cell_force_n + float(self._rng.normal(0.0, self.noise_n))  # truth: the oracle is the load cell
        self._contact = self._contact_rule.next(self._contact, value)
        return ForceEstimate(value, self.noise_n**2, self._contact, obs.stamp_s)


@dataclass(frozen=True)
class OpenLoopSchedule:
    """The fixed pressure a lab without force feedback uses per object class (by the object's force limit).

    Set from the hold pressures the oracle needed on the fragile suite (`gripcell bench fragile`
    reports them per object): one pressure per class, as a lab would settle on after a few trials."""

    delicate_limit_n: float = 1.0  # objects up to this limit are delicate (N)
    medium_limit_n: float = 3.0  # ... up to this, medium; above, firm (N)
    delicate_pa: float = 45e3  # (Pa)
    medium_pa: float = 50e3  # (Pa)
    firm_pa: float = 56e3  # (Pa)

    def pressure_for(self, force_limit_n: float) -> float:
        if force_limit_n <= self.delicate_limit_n:
            return self.delicate_pa
        return self.medium_pa if force_limit_n <= self.medium_limit_n else self.firm_pa


class OpenLoopSource:
    """No force sensing: the schedule's pressure for the object's class, 'contact' once the pouches hold it."""

    name = "open-loop"

    def __init__(self, force_limit_n: float, schedule: OpenLoopSchedule | None = None) -> None:
        self.pressure_pa = (schedule or OpenLoopSchedule()).pressure_for(force_limit_n)
        self._contact = False

    def update(self, obs: Observation) -> ForceEstimate:
        reached = obs.pressure_measured_pa >= 0.95 * self.pressure_pa
        self._contact = reached or (self._contact and obs.pressure_measured_pa > 0.3 * self.pressure_pa)
        return ForceEstimate(0.0, 0.0, self._contact, obs.stamp_s, pressure_pa=self.pressure_pa)
