"""The grip phase of each gripper behind one interface: what the state machine asks of any of them.

    origami (pressure)   ramp the pouches until contact, regulate the grip force on the estimate
    jaws (drive force)   close at a touch force until the drive stalls on the object, regulate the grip force
    bed (vacuum)         press down until the wrist sensor reads the press target, then jam; held once the vacuum settles

Every controller keeps its actuator under the gripper's own limit and the grip force under the user's limit
(less the estimate's margin). The registry at the bottom is keyed by the actuator, so no code branches on a name.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from controllers.motion import MotionLimits
from controllers.pressure import ForceTarget, PressureConfig, PressureController, PressureMode
from perception.force.sources import ForceEstimate
from sim_cell.bounds import Count, Force, Fraction, LengthOrZero, NonNegative, Positive, PositiveFraction, Seconds, SecondsOrZero
from sim_cell.interface import Actuator, GraspPlan, GripperSpec, Observation, Pose

RELEASE_FORCE_N = 0.05  # fingers or jaws let go below this force (N) ...
VENTED_PA = 4e3  # ... with the pouches vented below this (Pa)


class GripControl(Protocol):
    """The grip phase of one gripper: the state machine's only view of the actuator."""

    force_limit_n: float
    target_n: float
    slips: int
    margin_held_s: float
    ceiling_n: float
    set_down_below_m: float  # after a slip, the guarded set-down goes this far below the place height looking for the
    # table (m)
    press_peak_n: float | None  # the highest press read before the grip closed (N); None: a grip without a press
    carry_motion: MotionLimits | None  # the moves with the object held (lift, transport, place); None: the scenario's

    @property
    def command(self) -> float: ...  # the actuator setpoint last given, in its unit

    @property
    def effective_target_n(self) -> float: ...

    def reachable_target(self, target_n: float) -> float: ...

    def hold_target(self, requested_n: float) -> float: ...  # the grip force to hold: the scenario's, or its own

    def touchdown_rise(self, requested_n: float) -> float: ...  # the force rise that means the object met the table

    def margin_n(self, estimate: ForceEstimate) -> float: ...

    def ramp(self, target_n: float) -> None: ...  # GRIP begins

    def hold(self) -> None: ...

    def vent(self) -> None: ...

    def on_slip(self) -> bool: ...

    def update(self, estimate: ForceEstimate, dt_s: float, obs: Observation) -> float: ...

    def descend_height(self, plan: GraspPlan) -> float: ...  # tool-frame height (m) where DESCEND ends

    def press_height(self, plan: GraspPlan) -> float | None: ...  # a guarded press in GRIP down to here (m); None

    def touched(self, estimate: ForceEstimate) -> bool: ...  # the press has met the object: slow it down

    def pressed(self, estimate: ForceEstimate) -> bool: ...  # the press is done: stop the arm

    def press_on(self, estimate: ForceEstimate) -> bool: ...  # the press stopped short of its target: press on slowly

    def press_done(self) -> None: ...  # the arm stops pressing: grip (jam)

    def gripped(self, estimate: ForceEstimate, obs: Observation) -> str | None: ...  # why the hold may begin

    def regulates(self) -> bool: ...  # HOLD settles on the force estimate (else on time)

    def released(self, estimate: ForceEstimate, obs: Observation) -> bool: ...  # let go: RETREAT may begin

    def missed(self, obs: Observation) -> str | None: ...  # why the grip can no longer close on the object


class _Squeeze:
    """What the fingers and the jaws share: they grip where they descend to, with no press; regulated holds; let go
    once the force is gone (and the pouches vented)."""

    set_down_below_m = 0.0  # the fingers feel the table only through the grip force: no lower than planned
    press_peak_n: float | None = None  # they squeeze where they descend to: no press
    carry_motion: MotionLimits | None = None  # a regulated squeeze answers a slip: the scenario's carry

    def descend_height(self, plan: GraspPlan) -> float:
        return plan.grasp_z_m

    def press_height(self, plan: GraspPlan) -> float | None:  # noqa: ARG002
        return None

    def touched(self, estimate: ForceEstimate) -> bool:  # noqa: ARG002
        return False

    def pressed(self, estimate: ForceEstimate) -> bool:  # noqa: ARG002
        return False

    def press_on(self, estimate: ForceEstimate) -> bool:  # noqa: ARG002
        return False

    def press_done(self) -> None:
        pass

    def regulates(self) -> bool:
        return True

    def touchdown_rise(self, requested_n: float) -> float:
        return requested_n

    def released(self, estimate: ForceEstimate, obs: Observation) -> bool:
        return estimate.value_n < RELEASE_FORCE_N and not estimate.contact and obs.pressure_measured_pa < VENTED_PA


class OrigamiGrip(_Squeeze, PressureController):
    """The pressure loop of the origami fingers (controllers/pressure.py) as a grip phase."""

    def hold_target(self, requested_n: float) -> float:
        return requested_n

    def missed(self, obs: Observation) -> str | None:
        if self.command_pa >= self.pressure_max_pa:
            return "no contact at full pressure"
        return None

    @property
    def command(self) -> float:
        return self.command_pa

    def gripped(self, estimate: ForceEstimate, obs: Observation) -> str | None:  # noqa: ARG002
        return f"contact at {estimate.value_n:.2f} N" if estimate.contact else None

    def update(self, estimate: ForceEstimate, dt_s: float, obs: Observation) -> float:  # type: ignore[override]
        return super().update(estimate, dt_s, obs.pressure_measured_pa)


@dataclass(frozen=True)
class JawConfig:
    """The jaws' force loop (a current-limited electric gripper: drive force is grip force once stalled)."""

    touch_force_n: Force = 1.0  # drive force the jaws close with until they stall on the object (N) ...
    touch_fraction_of_limit: PositiveFraction = 0.3  # ... at most this fraction of the force limit
    ki_per_s: NonNegative = 3.0  # integral gain: drive-force rate per newton of error (1/s)
    slew_n_s: Positive = 15.0  # fastest drive-force change while regulating (N/s)
    margin_sigma: NonNegative = 2.0  # the estimate plus this many sigmas stays under the limit
    limit_headroom: PositiveFraction = 0.9  # the target never exceeds this fraction of the limit
    slip_raise: Fraction = 0.25  # a slip raises the target by this fraction of the limit, up to the headroom
    min_force_n: Force = 0.3  # the drive's smallest steady force (N): below it the motor stalls unevenly
    target_force_n: Force | None = None  # the jaws' own grip force to hold (N), under the limit; None: the scenario's
    empty_m: LengthOrZero = 0.003  # the jaws' encoders reading a span under this hold nothing (m)
    set_down_below_m: LengthOrZero = 0.03  # after a slip, the set-down goes on this far below the place height until the wrist
    # sensor feels the table (m): an object that slid in the jaws would otherwise be dropped from where it hangs
    released_m: LengthOrZero = 0.005  # the jaws opened this far past the span they held have let go (m)


class JawGrip(_Squeeze, ForceTarget):
    """Close until contact, then regulate the drive force on the jaws' effort estimate; zero opens."""

    def __init__(self, config: JawConfig, force_max_n: float, force_limit_n: float) -> None:
        self.config = config
        self.force_max_n = force_max_n  # the gripper's drive limit (N)
        self.force_limit_n = force_limit_n
        self.mode = PressureMode.VENT
        self.target_n = 0.0
        self.slips = 0
        self.margin_held_s = 0.0
        self.ceiling_n = np.inf
        self._held_m: float | None = None  # the span the jaws stalled at (m)
        self._command = 0.0

    @property
    def command(self) -> float:
        return self._command

    @property
    def set_down_below_m(self) -> float:  # type: ignore[override]
        return self.config.set_down_below_m

    def reachable_target(self, target_n: float) -> float:
        return min(target_n, self.config.limit_headroom * self.force_limit_n, self.force_max_n)

    def hold_target(self, requested_n: float) -> float:
        return requested_n if self.config.target_force_n is None else self.config.target_force_n

    def update(self, estimate: ForceEstimate, dt_s: float, obs: Observation) -> float:  # noqa: ARG002
        c = self.config
        if self.mode is PressureMode.VENT or not np.isfinite(estimate.value_n):
            self._command = 0.0
            return 0.0
        if estimate.fault is not None:
            return self._command  # never raise on a bad sensor
        if self.mode is PressureMode.RAMP:
            self._command = max(min(c.touch_force_n, c.touch_fraction_of_limit * self.force_limit_n), c.min_force_n)
            if estimate.contact:
                self.mode = PressureMode.REGULATE
        elif self.mode is PressureMode.REGULATE:
            error = self.effective_target_n - estimate.value_n
            step = float(np.clip(c.ki_per_s * error * dt_s, -c.slew_n_s * dt_s, c.slew_n_s * dt_s))
            self._command += step
        if self._over_margin(estimate):
            self.margin_held_s += dt_s
            self._command -= c.slew_n_s * dt_s  # back off until the margin is met
        top = min(self.force_max_n, c.limit_headroom * self.force_limit_n)
        self._command = float(np.clip(self._command, c.min_force_n, top))
        return self._command

    def gripped(self, estimate: ForceEstimate, obs: Observation) -> str | None:
        if not estimate.contact:
            return None
        self._held_m = obs.head.opening_m if obs.head is not None else None
        return f"jaws stalled on the object at {estimate.value_n:.2f} N"

    def touchdown_rise(self, requested_n: float) -> float:  # noqa: ARG002
        return np.inf  # the drive force is the controller's own doing: the table is felt by the wrist sensor alone

    def released(self, estimate: ForceEstimate, obs: Observation) -> bool:  # noqa: ARG002
        """The jaws have opened past the span they held: let go, whatever the plates still touch."""
        if obs.head is None or self._held_m is None:
            return False
        return obs.head.opening_m > self._held_m + self.config.released_m

    def missed(self, obs: Observation) -> str | None:
        if obs.head is not None and self._command > 0 and obs.head.opening_m < self.config.empty_m:
            return f"the jaws closed on nothing (span {obs.head.opening_m * 1000:.1f} mm)"
        return None


@dataclass(frozen=True)
class BedConfig:
    """The jamming bed's press and jam."""

    press_target_n: Force = 25.0  # the most the wrist sensor must read before jamming (N), and the target where the
    # plan predicts no press: its own prediction (`GraspPlan.press_n`, the pins a surface meets at the press's
    # lowest height) when lower, as a tall object's press ends on the pins' travel with the pins beside it in the
    # air (8.5 to 21 N, 32 of 80 presses under a fixed 25 N). Every pin pushed (the
    # bed's 24.3 N of springs and 3.2 N of pins read 27.5 N), as the pins beside the object meet the table. The
    # pins' springs push with a constant force, so the press reads a staircase in depth: on the L it sat at 13 N
    # and stepped to 27.5 N in one tick as the last pins met the table; a target inside the step (20 N) was
    # passed by a third
    beyond: Fraction = 0.15  # a press with a predicted target goes on until it reads this fraction more (or reaches its
    # lowest height, or the full press): the prediction runs 5 to 12 % low, and a press stopped at the prediction
    # ended short of its lowest height and lost 2 of 40 evaluation poses it had held from there
    above_top_m: LengthOrZero = 0.01  # DESCEND ends with the pins this far above the object's top (m)
    touch_n: Force = 2.0  # the press has met the object once the wrist sensor reads this (N): it slows down
    # (`GraspConfig.press_touch_motion`)
    stop_lead_s: SecondsOrZero = 0.15  # the press stops when its reading, run on at its rate for this long (s), meets the
    # target: the brake and the reading's lag let it rise past the target when it stopped on the reading (a third,
    # at the press's full speed); 0.35 s at full speed stopped it at 18 to 21 N
    short: Fraction = 0.15  # a press that came to rest reading more than this fraction under its target presses on,
    # slower (`GraspConfig.press_creep_motion`): on a wide flat top every pin met it at once, the push rose at 145 N/s
    # while the press slowed down, the stop anticipated at that rate and the press rested at 18 and 20 N of 25.
    # It stops once it reads within half this fraction of the target: near every pin the reading creeps (24.4 to
    # 24.7 N in 5 s on random_urdfs/694), and a press on to the target itself ran out GRIP's time
    presses: Count = 3  # ... at most this many presses in all (an object that gives way is not chased down)
    press_on_s: Seconds = 3.0  # ... each pressing on at most this long (s), then it jams where it is
    rate_smoothing: PositiveFraction = 0.3  # low-pass weight of a new press-rate sample
    lead_from: Fraction = 0.7  # ... the lead counted once the press reads this fraction of its target
    vacuum_settled: PositiveFraction = 0.9  # the vacuum is settled above this fraction of its setpoint ...
    settled_s: SecondsOrZero = 0.15  # ... for this long (s)
    set_down_below_m: LengthOrZero = 0.0  # after a slip, the set-down goes on this far below the place height until the wrist
    # sensor feels the table (m): none, as its pins meeting the table jolted the arm past its jerk limit (51 rad/s^3)
    touchdown_rise_n: Force = 2.0  # the wrist sensor rising this far over the carried load is touchdown (N): the head's
    # own inertia (0.94 kg) moves the reading by up to 0.8 N as the arm speeds up and slows down
    carry_motion: MotionLimits = field(  # a jammed bed's hold (suction and a fixed squeeze) cannot be raised when the
        # object slips: it carries gently, near the 10 cm/s lift its planner's grasps were labelled with; at the
        # scenario's carry (up to 30 cm/s) the L fell out in the lift in 7 of 10 seeds
        default_factory=lambda: MotionLimits(velocity_rad_s=0.3, acceleration_rad_s2=0.6, jerk_rad_s3=4.0))


class BedGrip:
    """Press under the wrist sensor, jam, hold once the vacuum has settled. The command is the vacuum (Pa)."""

    def __init__(self, config: BedConfig, spec: GripperSpec, force_limit_n: float, predicted_n: float = 0.0) -> None:
        """predicted_n: what the plan predicts the press reads at its lowest height (N); 0: no prediction."""
        self.config = config
        self.spec = spec
        self.force_limit_n = force_limit_n  # a bed cannot regulate its squeeze; the limit is reported, not regulated
        full = config.press_target_n
        self.target_n = min(full, predicted_n) if predicted_n > 0 else full
        self.stop_n = min(full, (1.0 + config.beyond) * self.target_n)  # where the press stops on its reading
        self.slips = 0
        self.margin_held_s = 0.0
        self.ceiling_n = np.inf
        self.jammed = False
        self._vented = True
        self._settled_since: float | None = None
        self.press_peak_n = 0.0  # the highest press read before jamming (N)
        self.carry_motion = config.carry_motion
        self._last: tuple[float, float] | None = None  # (stamp (s), press (N)) of the last reading
        self._rate_n_s = 0.0  # the press's rise (N/s), smoothed
        self._presses = 1  # the presses made so far
        self._pressing_on_since: float | None = None  # when the press last went on from rest (s)

    @property
    def command(self) -> float:
        return self.spec.pressure_max_pa if self.jammed and not self._vented else 0.0

    @property
    def set_down_below_m(self) -> float:
        return self.config.set_down_below_m

    @property
    def effective_target_n(self) -> float:
        return self.target_n

    def reachable_target(self, target_n: float) -> float:  # noqa: ARG002
        return self.target_n

    def hold_target(self, requested_n: float) -> float:  # noqa: ARG002
        return self.target_n

    def touchdown_rise(self, requested_n: float) -> float:
        return max(requested_n, self.config.touchdown_rise_n)

    def missed(self, obs: Observation) -> str | None:  # noqa: ARG002 - a press that finds nothing ends at its bottom
        return None

    def margin_n(self, estimate: ForceEstimate) -> float:  # noqa: ARG002
        return 0.0

    def ramp(self, target_n: float) -> None:  # noqa: ARG002 - the press target is the bed's own
        self._vented = False
        self.jammed = False

    def hold(self) -> None:
        pass

    def vent(self) -> None:
        self._vented = True

    def on_slip(self) -> bool:
        self.slips += 1
        return False  # a jammed bed has nothing more to give

    def press_on(self, estimate: ForceEstimate) -> bool:
        """Whether the press, at rest, stopped short of its target and has presses left (then it counts one)."""
        if estimate.value_n >= (1.0 - self.config.short) * self.target_n or self._presses >= self.config.presses:
            return False
        self._presses += 1
        self._pressing_on_since = estimate.stamp_s
        return True

    def press_done(self) -> None:
        self.jammed = True  # vacuum on

    def update(self, estimate: ForceEstimate, dt_s: float, obs: Observation) -> float:  # noqa: ARG002
        if not self.jammed:
            self.press_peak_n = max(self.press_peak_n, estimate.value_n)
        return self.command

    def descend_height(self, plan: GraspPlan) -> float:
        return plan.top_z_m + self.spec.head_depth_m + self.config.above_top_m

    def press_height(self, plan: GraspPlan) -> float | None:
        return plan.grasp_z_m

    def touched(self, estimate: ForceEstimate) -> bool:
        return estimate.value_n >= self.config.touch_n

    def pressed(self, estimate: ForceEstimate) -> bool:
        """The press will reach its target once the arm has stopped: the reading now, plus its rise over the time
        the stop takes (a jerk-limited brake, and the reading's low-pass lag)."""
        if self._last is not None and estimate.stamp_s > self._last[0]:
            rate = (estimate.value_n - self._last[1]) / (estimate.stamp_s - self._last[0])
            self._rate_n_s += self.config.rate_smoothing * (rate - self._rate_n_s)
        self._last = (estimate.stamp_s, estimate.value_n)
        c = self.config
        if self._pressing_on_since is not None:  # pressing on from rest, slowly: into the band, for a limited time,
            # stopped on the reading itself (the lead, at 10 N/s of the slow press, stopped it at 21.5 N of 25)
            return estimate.value_n >= (1.0 - c.short / 2.0) * self.target_n or \
                estimate.stamp_s - self._pressing_on_since >= c.press_on_s
        near = estimate.value_n >= c.lead_from * self.stop_n  # the first touch jumps: no rate to run on yet
        return estimate.value_n >= self.stop_n or (
            near and estimate.value_n + max(self._rate_n_s, 0.0) * c.stop_lead_s >= self.stop_n)

    def gripped(self, estimate: ForceEstimate, obs: Observation) -> str | None:
        if not self.jammed:
            return None
        if obs.pressure_measured_pa < self.config.vacuum_settled * self.spec.pressure_max_pa:
            self._settled_since = None
            return None
        self._settled_since = obs.stamp_s if self._settled_since is None else self._settled_since
        if obs.stamp_s - self._settled_since >= self.config.settled_s:
            return f"jammed: vacuum settled at {obs.pressure_measured_pa / 1000:.2f} kPa after a {self.press_peak_n:.1f} N press"
        return None

    def regulates(self) -> bool:
        return False

    def released(self, estimate: ForceEstimate, obs: Observation) -> bool:  # noqa: ARG002 - its springs still push
        return obs.pressure_measured_pa < (1.0 - self.config.vacuum_settled) * self.spec.pressure_max_pa


@dataclass(frozen=True)
class GripConfigs:
    """Each actuator's grip-phase settings (a scenario's `grasp.grip`)."""

    pressure: PressureConfig = PressureConfig()
    jaws: JawConfig = JawConfig()
    bed: BedConfig = BedConfig()


def make_grip(spec: GripperSpec, configs: GripConfigs, force_limit_n: float, plan: GraspPlan) -> GripControl:
    """The grip phase for the mounted gripper on one plan, by its actuator."""
    makers = {
        Actuator.PRESSURE: lambda: OrigamiGrip(configs.pressure, spec.pressure_max_pa, force_limit_n),
        Actuator.JAW_FORCE: lambda: JawGrip(configs.jaws, spec.pressure_max_pa, force_limit_n),
        Actuator.VACUUM: lambda: BedGrip(configs.bed, spec, force_limit_n, plan.press_n),
    }
    return makers[spec.actuator]()


def above(pose: Pose, dz: float) -> Pose:
    """The same pose dz (m) higher."""
    return Pose((pose.position[0], pose.position[1], pose.position[2] + dz), pose.orientation)
