"""The grasp state machine: what to do next, from observation and force estimate.

The loop decides *when* (it calls `tick` once per control period); this decides *what*.
Every state has a guard that leads on and a timeout that fails with a reason. One machine for
every gripper: where they differ (how far down, whether the grip is a press, what the hold waits
for) it asks the gripper's grip phase (`controllers/grip.py`). It plans from a `GraspPlan` made on
the overhead camera, never from the simulator's truth.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field
from typing import Annotated

import numpy as np

from controllers.grip import GripConfigs, GripControl, above, make_grip
from controllers.motion import JointMove, MotionError, MotionLimits, Setpoint
from perception.force.sources import ForceEstimate
from sim_cell.bounds import (
    Bounds,
    Force,
    ForceLimit,
    Fraction,
    Length,
    LengthOrZero,
    Positive,
    PositiveFraction,
    Seconds,
    SecondsOrZero,
    Workspace,
)
from sim_cell.interface import Approach, ArmSetpoint, Cell, Command, GraspPlan, Observation, Pose


class GraspState(enum.Enum):
    APPROACH = "approach"
    DESCEND = "descend"
    GRIP = "grip"
    HOLD = "hold"
    LIFT = "lift"
    TRANSPORT = "transport"
    PLACE = "place"
    RELEASE = "release"
    RETREAT = "retreat"
    REGRASP = "regrasp"  # a grasp failed before the object left the table: open, clear the camera's view, plan again
    DONE = "done"
    FAILED = "failed"


TERMINAL = (GraspState.DONE, GraspState.FAILED)
CARRYING = (GraspState.HOLD, GraspState.LIFT, GraspState.TRANSPORT, GraspState.PLACE)  # a slip here means the grip gave
CARRY_NEXT = {GraspState.LIFT: GraspState.TRANSPORT, GraspState.TRANSPORT: GraspState.PLACE,
              GraspState.PLACE: GraspState.RELEASE}  # where each carrying state leads once its move is done


class Task(enum.Enum):
    """What a grasp is for."""

    PICK_PLACE = "pick-and-place"  # carry the object to `place_xy_m`, set it down and let go
    GRASP_HOLD = "grasp-and-hold"  # the seed's test: grasp, lift, hold it lifted `hold_lifted_s`; done, still held


@dataclass(frozen=True)
class StateTimeouts:
    """Longest time (s) the machine may stay in each state before it fails."""

    approach: Seconds = 6.0
    descend: Seconds = 4.0
    grip: Seconds = 14.0  # the touch ramp is slow under a low force limit, and so is the bed's press once it has met
    # the object (5.5 to 8.6 s on five evaluation poses)
    hold: Seconds = 4.0
    lift: Seconds = 4.0
    transport: Seconds = 6.0
    place: Seconds = 6.0
    release: Seconds = 3.0
    retreat: Seconds = 4.0
    regrasp: Seconds = 8.0  # open, rise and go home (then the loop plans again)

    def of(self, state: GraspState) -> float:
        return float(getattr(self, state.value))


@dataclass(frozen=True)
class GraspConfig:
    """A pick-and-place task and how to grip."""

    task: Task = Task.PICK_PLACE  # pick and place, or the seed's grasp-and-hold test (`gripcell eval planner`)
    place_xy_m: tuple[Workspace, Workspace] = (0.55, 0.22)  # where the object goes (m, world)
    approach_height_m: Length = 0.12  # TCP above the grasp point before descending (m)
    lift_height_m: Length = 0.15  # how far the object is lifted (m)
    target_force_n: Force = 1.5  # grip force to hold (N)
    target_fraction_of_limit: PositiveFraction = 0.9  # ... at most this fraction of the force limit; slips raise it from there
    min_target_fraction: PositiveFraction = 0.5  # the target may come down this far to keep the estimate's margin under the
    # limit; an estimate too uncertain for even that aborts the grip (vents) instead of risking the object
    uncertain_s: SecondsOrZero = 0.3  # ... once it has been too uncertain for this long (s)
    ceiling_gap: Fraction = 0.05  # the capped target sits this fraction of the limit below where the margin backs off
    force_limit_n: ForceLimit = 4.0  # grip force never to exceed (N): the user's, or the object's declared break force
    force_tolerance: PositiveFraction = 0.15  # a grip is settled within this fraction of the target
    settle_s: SecondsOrZero = 0.4  # ... for this long (s)
    contact_lost_s: Seconds = 0.2  # no contact for this long while carrying is a drop (s)
    touchdown_rise_n: Force = 0.4  # while placing, grip force this far above the carried force is touchdown (N) ...
    touchdown_rise_of_limit: PositiveFraction = 0.2  # ... or this fraction of the force limit, if less: a wedge must not crush it
    slip_place_raise_m: LengthOrZero = 0.02  # after a slip the object sits lower in the fingers: set it down from this
    # higher (m), where the gripper's wrist image cannot tell by how much (`ForceEstimate.sunk_m`)
    sink_trusted_m: LengthOrZero = 0.004  # ... where it measured a sink within this either way (m), the set-down ends by
    # it (`sink_gain`): most slips the origami's image sees turn the object, not sink it, and its release 2 cm up
    # dropped it (the tofu's, measured -0.2 mm of a -0.1 mm sink); a pull's 12 to 20 mm sink changes the patch past
    # measuring in the first frame that shows it (`bench slip`), and the set-down is raised as before. A reading far
    # up the image is no sink (the object turned, or the match is off): raised too
    sink_gain: Positive = 1.5  # ... this many times the measured sink above the place height: the patch's shift blends
    # the object's with the fingers' (which stay put), and an object moving 1 to 2 px over a still background reads
    # 0.77 to 0.88 of it
    set_down_m: LengthOrZero = 0.04  # the last this much of the place move is a slow, guarded one (m): an object that
    # slipped in the fingers meets the table early, and the touchdown must be seen before the fingers wedge it
    set_down_motion: MotionLimits = field(
        default_factory=lambda: MotionLimits(velocity_rad_s=0.12, acceleration_rad_s2=0.6, jerk_rad_s3=4.0)
    )
    timeouts: StateTimeouts = field(default_factory=StateTimeouts)
    motion: MotionLimits = field(  # moves without the object: planned at 60 % of the arm's 15 rad/s^3, since its
        # position servo adds up to half again to the executed jerk (measured on the joints every tick)
        default_factory=lambda: MotionLimits(velocity_rad_s=1.2, acceleration_rad_s2=3.0, jerk_rad_s3=9.0))
    carry_motion: MotionLimits = field(  # gentler moves with the object in the fingers
        default_factory=lambda: MotionLimits(velocity_rad_s=0.8, acceleration_rad_s2=1.5, jerk_rad_s3=8.0)
    )
    descend_motion: MotionLimits = field(  # a top-down head goes down and presses slowly
        default_factory=lambda: MotionLimits(velocity_rad_s=0.25, acceleration_rad_s2=1.0, jerk_rad_s3=6.0)
    )
    press_motion: MotionLimits = field(  # the bed's guarded press onto the object: slow, so that it stops within
        # a millimetre or two once the wrist sensor reads the target
        default_factory=lambda: MotionLimits(velocity_rad_s=0.03, acceleration_rad_s2=0.6, jerk_rad_s3=6.0)
    )
    press_touch_motion: MotionLimits = field(  # ... slower once it has met the object (the grip's `touched`): at the
        # press speed the pins' push rose at up to 140 N/s, and a stop anticipated at that rate ended at 18 to 21 N
        # against a 25 N target, too little pressed to hold (lost in the lift where the trial cell held)
        default_factory=lambda: MotionLimits(velocity_rad_s=0.01, acceleration_rad_s2=0.6, jerk_rad_s3=6.0)
    )
    press_creep_motion: MotionLimits = field(  # ... and slower again when it came to rest short of its target and
        # presses on (the grip's `press_on`): from rest, at a third of the touch speed, the push rises slowly enough
        # for the stop to anticipate it
        default_factory=lambda: MotionLimits(velocity_rad_s=0.003, acceleration_rad_s2=0.6, jerk_rad_s3=6.0)
    )
    place_above_m: LengthOrZero = 0.004  # set down this far above the height it was gripped at (m)
    hold_lifted_s: SecondsOrZero = 0.0  # the object stays lifted this long before the transport (s): the seed's
    # Grasp-and-Hold test (`gripcell eval planner`) holds it 15 s
    attempts: Annotated[int, Bounds(1, 10)] = 3  # grasps tried: one that fails before the object has left the table
    # (the head came down on it, the grip did not close, the lift left it behind) is let go of and planned again
    # on a fresh overhead frame, away from the grasps that failed
    grip: GripConfigs = field(default_factory=GripConfigs)


@dataclass(frozen=True)
class Transition:
    """One state change: when, from, to and why."""

    stamp_s: float
    source: GraspState
    target: GraspState
    reason: str


def _quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return np.array([
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    ])


def _yaw_of(q: tuple[float, float, float, float]) -> float:
    x, y, z, w = q
    return float(np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))


def symmetric_yaw(yaw: float) -> float:
    """The same squeeze axis as `yaw` (rad), in [-pi/2, pi/2): a symmetric gripper keeps its wrist near zero."""
    return (yaw + np.pi / 2) % np.pi - np.pi / 2


def top_down(position: np.ndarray, yaw: float, wrap: bool = True) -> Pose:
    """TCP pose pointing straight down, squeeze axis at `yaw` (rad) about world z (wrapped: `symmetric_yaw`)."""
    if wrap:
        yaw = symmetric_yaw(yaw)
    q_yaw = np.array([0.0, 0.0, np.sin(yaw / 2), np.cos(yaw / 2)])
    q_down = np.array([1.0, 0.0, 0.0, 0.0])
    return Pose(tuple(float(v) for v in position), tuple(float(v) for v in _quat_mul(q_yaw, q_down)))


class GraspStateMachine:
    """Pick the cell's object, carry it to the place pose, release and retreat."""

    def __init__(self, cell: Cell, config: GraspConfig, start: Observation, plan: GraspPlan) -> None:
        self.cell = cell
        self.config = config
        self.force_limit_n = config.force_limit_n
        self.state = GraspState.APPROACH
        self.transitions: list[Transition] = []
        self.failure_reason = ""
        self.events: list[tuple[float, str, str]] = []  # (sim time (s), kind: "slip", "fault", "press" or "regrasp", what)
        self.fault: str | None = None  # the first sensing fault seen
        self.moves: list[JointMove] = []
        self.tried: list[GraspPlan] = []  # the plans of the grasps that failed and were let go of
        self._home_q = start.arm_q.copy()  # where the arm clears the overhead camera's view
        self._entered_s = start.stamp_s
        self._setpoint = Setpoint(start.arm_q.copy(), np.zeros(cell.arm_dof), np.zeros(cell.arm_dof))
        self._begin(plan, start.arm_q)
        self._enter(GraspState.APPROACH, start.stamp_s, "start")

    def _begin(self, plan: GraspPlan, seed_q: np.ndarray) -> None:
        """The state of one grasp, on `plan`: a fresh grip phase, its target and its poses."""
        self.plan = plan
        self.grip: GripControl = make_grip(self.cell.gripper, self.config.grip, self.force_limit_n, plan)
        self.target_force_n = self.grip.reachable_target(  # what GRIP regulates to
            min(self.grip.hold_target(self.config.target_force_n),
                self.config.target_fraction_of_limit * self.force_limit_n))
        self.hold_pressure_pa: float | None = None  # the pressure when the grip settled (Pa)
        self._move: JointMove | None = None
        self._settled_since: float | None = None
        self._no_contact_since: float | None = None
        self._uncertain_since: float | None = None
        self._setting_down = False  # PLACE is in its slow, guarded last stretch
        self._pressing = False  # GRIP is in a guarded press (the bed)
        self._press_pose: Pose | None = None  # ... down to here
        self._press_slowed = False  # ... slowed to its touch motion once it met the object
        self._press_bottomed = False  # ... and stopped at its lowest height, not on its reading
        self._braking = False  # ... and the arm is stopping before the bed jams
        self._homing = False  # REGRASP is on its way home, clear of the overhead camera
        self._carried_n = 0.0
        self._sunk_m: float | None = None  # how far the held object sank in the fingers, by the gripper's image (m)
        self._lifted_since: float | None = None  # LIFT's move ended: the lifted hold runs from here
        self.grip_width_m = plan.width_m
        self._grasp_pose, self._place_pose = self._plan_poses(seed_q)

    @property
    def wants_plan(self) -> bool:
        """REGRASP is home, out of the overhead camera's view: the loop plans again and calls `replan`."""
        return self.state is GraspState.REGRASP and self._homing and self._move_done()

    @property
    def regrasps(self) -> list[str]:
        """Why each grasp that was let go of failed, in order."""
        return [t.reason for t in self.transitions if t.target is GraspState.REGRASP]

    @property
    def attempts(self) -> int:
        """Grasps tried so far: those let go of, and the one under way (none while waiting for a new plan)."""
        return len(self.tried) + (self.state is not GraspState.REGRASP)

    def replan(self, plan: GraspPlan, obs: Observation) -> None:
        """Try again on `plan`, made on a fresh overhead frame away from the grasps in `tried`."""
        self._begin(plan, obs.arm_q)
        self._enter(GraspState.APPROACH, obs.stamp_s,
                    f"grasp {len(self.tried) + 1} of at most {self.config.attempts}, planned on a fresh overhead frame")

    # ----- geometry ------------------------------------------------------------------------
    def _plan_poses(self, seed_q: np.ndarray) -> tuple[Pose, Pose]:
        """Grasp and place poses at the planned yaw or, every gripper being symmetric, turned by 180 degrees:
        the first whose approach, grasp and place the arm reaches (the IK fails near some wrist angles)."""
        plan, c = self.plan, self.config
        z = self.grip.descend_height(plan)
        press = self.grip.press_height(plan)
        wrapped = symmetric_yaw(plan.yaw_rad)
        for yaw in (wrapped, wrapped + np.pi):
            grasp = top_down(np.array([plan.x_m, plan.y_m, z]), yaw, wrap=False)
            place = top_down(np.array([c.place_xy_m[0], c.place_xy_m[1], (press or z) + c.place_above_m]), yaw, wrap=False)
            try:
                for pose in (self._above(grasp, c.approach_height_m), grasp, self._above(place, c.lift_height_m), place):
                    self.cell.inverse_kinematics(pose, seed_q)
            except ValueError:
                continue
            return grasp, place
        return top_down(np.array([plan.x_m, plan.y_m, z]), wrapped, wrap=False), \
            top_down(np.array([c.place_xy_m[0], c.place_xy_m[1], (press or z) + c.place_above_m]), wrapped, wrap=False)

    def _above(self, pose: Pose, dz: float) -> Pose:
        return above(pose, dz)

    # ----- transitions ---------------------------------------------------------------------
    def _enter(self, state: GraspState, now: float, reason: str) -> None:
        self.transitions.append(Transition(now, self.state, state, reason))
        self.state = state
        self._entered_s = now
        self._settled_since = None
        self._no_contact_since = None
        self._lifted_since = None
        targets = {
            GraspState.APPROACH: self._above(self._grasp_pose, self.config.approach_height_m),
            GraspState.DESCEND: self._grasp_pose,
            GraspState.LIFT: self._above(self._grasp_pose, self.config.lift_height_m),
            GraspState.TRANSPORT: self._above(self._place_pose, self.config.lift_height_m),
            GraspState.PLACE: self._above(self._place_pose, self.config.set_down_m),
            GraspState.RETREAT: self._above(self._place_pose, self.config.approach_height_m),
            GraspState.REGRASP: self._above(self._grasp_pose, max(self.config.approach_height_m,
                                                                   self.config.lift_height_m)),
        }
        self._move = None
        if state is GraspState.FAILED and np.any(self._setpoint.qd != 0.0):
            self._brake(now)  # failing mid-move: stop jerk-limited, never in one tick
        if state in targets:
            limits = self.config.descend_motion if state is GraspState.DESCEND and self._top_down else None
            self._start_move(targets[state], now, limits)
        if state is GraspState.GRIP:
            self.grip.ramp(self.target_force_n)
            press = self.grip.press_height(self.plan)
            if press is not None:  # the bed: a slow guarded press down onto the object
                self._pressing, self._press_slowed = True, False
                self._press_pose = Pose((self._grasp_pose.position[0], self._grasp_pose.position[1], press),
                                        self._grasp_pose.orientation)
                self._start_move(self._press_pose, now, self.config.press_motion)
        elif state in (GraspState.RELEASE, GraspState.FAILED, GraspState.REGRASP):
            self.grip.vent()

    @property
    def _top_down(self) -> bool:
        return self.cell.gripper.approach is Approach.TOP

    def _brake(self, now: float) -> None:  # noqa: ARG002
        """Stop the arm where it is, jerk-limited (a Ruckig move to rest, never a velocity zeroed in one tick)."""
        self._move = JointMove.brake(self._setpoint, self.config.motion, self.cell.control_dt_s)
        self.moves.append(self._move)

    def _start_move(self, target: Pose, now: float, limits: MotionLimits | None = None) -> None:
        try:
            q = self.cell.inverse_kinematics(target, self._setpoint.q)
        except ValueError as err:
            self.fail(now, f"no path in {self.state.value}: {err}")
            return
        carrying = self.state in (GraspState.LIFT, GraspState.TRANSPORT, GraspState.PLACE)
        # a head with its own carry (the bed) also leaves the object at it: its pins push on it until they unload,
        # and a full-speed retreat off them jolted the arm past its jerk limit (17 rad/s^3 executed)
        leaving = self.state is GraspState.RETREAT and self.grip.carry_motion is not None
        gentle = carrying or leaving
        limits = limits or ((self.grip.carry_motion or self.config.carry_motion) if gentle else self.config.motion)
        self._move = JointMove(self._setpoint, q, limits, self.cell.control_dt_s)
        self.moves.append(self._move)

    def fail(self, now: float, reason: str, retry: bool = False) -> None:
        """End in FAILED with a reason (vents the gripper); or, for a grasp that failed before the object left the
        table (`retry`), let go and plan again while attempts remain. The side grasp is one plan: nothing to retry."""
        if retry and self._top_down and self.fault is None and len(self.tried) + 1 < self.config.attempts:
            self.tried.append(self.plan)
            self.events.append((now, "regrasp", f"grasp {len(self.tried)} failed: {reason}"))
            self._enter(GraspState.REGRASP, now, reason)
            return
        self.failure_reason = reason
        self._enter(GraspState.FAILED, now, reason)

    # ----- the tick ------------------------------------------------------------------------
    def tick(self, obs: Observation, estimate: ForceEstimate) -> Command:
        """Decide this tick's command from the observation and the force estimate."""
        now = obs.stamp_s
        arm = self._advance_motion(now)
        if self.state not in TERMINAL:
            self._guard(obs, estimate, now)
            if self.state not in TERMINAL and now - self._entered_s > self._timeout(self.state):
                held = self.grip.margin_held_s
                why = f" (the estimate's margin under the limit held the pressure back for {held:.1f} s)" if held > 0.1 else ""
                untouched = self.state in (GraspState.DESCEND, GraspState.GRIP, GraspState.HOLD) and not why
                self.fail(now, f"timeout in {self.state.value} after {self._timeout(self.state):.1f} s{why}",
                          retry=untouched)
        grip = self.grip.update(estimate, self.cell.control_dt_s, obs)
        return Command(arm=arm, grip=grip)

    def _timeout(self, state: GraspState) -> float:
        """How long the machine may stay in a state (s): LIFT's own and the lifted hold."""
        return self.config.timeouts.of(state) + (self.config.hold_lifted_s if state is GraspState.LIFT else 0.0)

    def _advance_motion(self, now: float) -> ArmSetpoint | None:
        if self._move is None:
            return ArmSetpoint(self._setpoint.q.copy(), np.zeros_like(self._setpoint.q))
        try:
            self._setpoint = self._move.update()
        except MotionError as err:
            self.fail(now, f"motion failed in {self.state.value}: {err}")
            return ArmSetpoint(self._setpoint.q.copy(), np.zeros_like(self._setpoint.q))
        return ArmSetpoint(self._setpoint.q.copy(), self._setpoint.qd.copy(), self._setpoint.qdd.copy())

    def _move_done(self) -> bool:
        return self._move is not None and self._move.finished

    def _guard(self, obs: Observation, est: ForceEstimate, now: float) -> None:
        s = self.state
        self._sunk_m = est.sunk_m  # before a fault's own answer, which may begin the set-down: none told through one
        if est.fault is not None and self._on_fault(est.fault, now):
            return
        # in the guarded set-down the table takes the object's weight: the load falling (or the object pushed in the
        # grip) is the touchdown, not a slip
        if est.slip and s in CARRYING and not self._setting_down:
            raised = self.grip.on_slip()
            self.events.append((now, "slip", f"slip in {s.value}: target {'raised to' if raised else 'already at'} "
                                             f"{self.grip.target_n:.2f} N"))
        if s is GraspState.APPROACH:
            if self.grip_width_m > self.cell.gripper.opening_m:
                self.fail(now, f"object {self.grip_width_m * 100:.1f} cm wide does not fit the "
                           f"{self.cell.gripper.opening_m * 100:.1f} cm opening")
            elif self._move_done():
                self._enter(GraspState.DESCEND, now, "above the object")
        elif s is GraspState.DESCEND and est.bump:
            height = obs.tcp_pose.position[2] - self._grasp_pose.position[2]
            self.fail(now, f"the head came down on something {100 * height:.1f} cm above its grasp height "
                           f"(its force estimate read {est.value_n:.1f} N)", retry=True)
        elif s is GraspState.DESCEND and self._move_done():
            self._enter(GraspState.GRIP, now, "at grasp height")
        elif s is GraspState.GRIP:
            self._guard_grip(obs, est, now)
        elif s is GraspState.HOLD:
            self._guard_hold(est, now)
        elif s in (GraspState.LIFT, GraspState.TRANSPORT, GraspState.PLACE):
            self._guard_carry(est, now)
        elif s is GraspState.RELEASE:
            if self.grip.released(est, obs) and now - self._entered_s > 0.3:
                self._enter(GraspState.RETREAT, now, "released")
        elif s is GraspState.RETREAT and self._move_done():
            self._enter(GraspState.DONE, now, "retreated")
        elif s is GraspState.REGRASP and self._move_done() and not self._homing:
            self._homing = True  # up, then home: out of the overhead camera's view of the object
            self._move = JointMove(self._setpoint, self._home_q, self.config.motion, self.cell.control_dt_s)
            self.moves.append(self._move)

    def _on_fault(self, fault: str, now: float) -> bool:
        """A sensing fault: before the object is lifted, vent and abort (it stays on the table); once lifted,
        hold the last safe pressure and carry on without trusting the force. True when the guards must not
        read the estimate."""
        if self.fault is None:
            self.fault = fault
            self.events.append((now, "fault", f"{fault} in {self.state.value}"))
        if self.state in (GraspState.APPROACH, GraspState.DESCEND, GraspState.GRIP, GraspState.HOLD):
            self.fail(now, f"aborted safely: {fault} during {self.state.value} (vented)")
            return True
        if self.state in (GraspState.LIFT, GraspState.TRANSPORT, GraspState.PLACE):
            if self._move_done():
                self._advance_carry(now, f" (force unobserved: {fault})")
            return True
        return False  # releasing or retreating: the guards go on

    def _margin_allows(self, est: ForceEstimate, now: float) -> bool:
        """Keep the target under the limit less the estimate's margin; fail safe if that leaves too little."""
        c = self.config
        if not np.isfinite(self.force_limit_n):  # no limit given: nothing to keep a margin under
            return True
        margin = self.grip.margin_n(est)
        room = self.force_limit_n - margin
        if room >= c.min_target_fraction * self.target_force_n:
            self._uncertain_since = None
            # the ceiling only comes down within a grasp: a light grip's estimate dips in and out of contact, and out
            # of it the open fingers' small uncertainty would lift the ceiling again (the wafer, 0.23 to 0.45 N)
            self.grip.ceiling_n = min(self.grip.ceiling_n, max(room - c.ceiling_gap * self.force_limit_n, 0.0))
            return True
        self._uncertain_since = self._uncertain_since if self._uncertain_since is not None else now
        if now - self._uncertain_since >= c.uncertain_s:
            self.fail(now, f"cannot grip safely: the estimate is uncertain by ±{margin:.2f} N (2 sigma) against the "
                           f"{self.force_limit_n:.2f} N limit (vented)")
            return False
        return True

    def _guard_grip(self, obs: Observation, est: ForceEstimate, now: float) -> None:
        if self._pressing:
            pressed = self.grip.pressed(est)
            if not pressed and not self._press_slowed and self.grip.touched(est):  # the same press, slower: a Ruckig
                self._press_slowed = True  # move from the arm's state, on to the same depth
                self._start_move(self._press_pose, now, self.config.press_touch_motion)
                return
            if pressed or self._move_done():
                how = f"press read {est.value_n:.1f} N" if pressed else "press reached its lowest height"
                self._pressing = False
                self._press_bottomed = not pressed
                self._braking = True
                self._brake(now)
                self.events.append((now, "press", how))
            return
        if self._braking:  # jam only once the arm is at rest: a locked bed pressed further crushes what it holds
            if self._move_done():
                self._braking = False
                if not self._press_bottomed and self.grip.press_on(est):  # at rest short of its target: on, slower
                    self._pressing = True
                    self._start_move(self._press_pose, now, self.config.press_creep_motion)
                    self.events.append((now, "press", f"press at rest read {est.value_n:.1f} N: pressing on slowly"))
                    return
                self.grip.press_done()
            return
        why = self.grip.gripped(est, obs)
        if why is not None:
            self._gripped_at(obs.tcp_pose.position[2])
            self._enter(GraspState.HOLD, now, why)
        elif (missed := self.grip.missed(obs)) is not None:
            self.fail(now, missed, retry=True)

    def _gripped_at(self, z_m: float) -> None:
        """Lift from, and set down at, the height the grip was made (the bed's press stops where its force says)."""
        g, p = self._grasp_pose, self._place_pose
        self._grasp_pose = Pose((g.position[0], g.position[1], z_m), g.orientation)
        self._place_pose = Pose((p.position[0], p.position[1], z_m + self.config.place_above_m), p.orientation)

    def _guard_hold(self, est: ForceEstimate, now: float) -> None:
        c = self.config
        if not self.grip.regulates():  # the bed: nothing to regulate once jammed
            self._settled_since = self._settled_since if self._settled_since is not None else now
            if now - self._settled_since >= c.settle_s:
                self._enter(GraspState.LIFT, now, f"jammed for {c.settle_s:.1f} s")
            return
        if est.pressure_pa is not None:  # open loop: nothing to settle on but time
            self._settled_since = self._settled_since if self._settled_since is not None else now
            if now - self._settled_since >= c.settle_s:
                self.hold_pressure_pa = self.grip.command
                self._enter(GraspState.LIFT, now, f"open loop: held {est.pressure_pa / 1000:.1f} kPa for {c.settle_s:.1f} s")
            return
        if not self._margin_allows(est, now):
            return
        target = self.grip.effective_target_n
        if abs(est.value_n - target) <= c.force_tolerance * target:
            self._settled_since = self._settled_since if self._settled_since is not None else now
            if now - self._settled_since >= c.settle_s:
                self.grip.hold()
                self.hold_pressure_pa = self.grip.command
                self._enter(GraspState.LIFT, now, f"grip settled at {est.value_n:.2f} N")
        else:
            self._settled_since = None

    def _guard_carry(self, est: ForceEstimate, now: float) -> None:
        if not est.contact:
            if self.state is GraspState.PLACE and self._setting_down and not est.in_view:  # it may already stand on
                # the table. With the object still in view the set-down goes on to its end, the place height: a light
                # grip's estimate dips anywhere in it, and a grip let go so fell 2.1 cm (the meringue, held-out, seed 2;
                # 4.4 cm from the set-down's top)
                self._enter(GraspState.RELEASE, now, "set down: contact ended at the place height")
                return
            if not est.in_view:  # contact lost, and the wrist image no longer shows the object (or cannot tell); while
                # it does, the object is carried on: a light grip's estimate dips to nothing with the object still in
                # the fingers (the meringue's under 0.04 N at 0.1 to 0.19 N true)
                self._no_contact_since = self._no_contact_since if self._no_contact_since is not None else now
                if now - self._no_contact_since >= self.config.contact_lost_s:
                    self.fail(now, f"object lost during {self.state.value}: no contact for "
                               f"{self.config.contact_lost_s:.2f} s", retry=self.state is GraspState.LIFT)
                return
        self._no_contact_since = None
        if est.contact and self.state in (GraspState.LIFT, GraspState.TRANSPORT):
            self._carried_n = est.value_n
        # A slip's raised target may still be being reached as the place begins: that rise is the grip's own doing, not
        # the table (a paper cup let go 3 cm short of its goal so); a regulated grip's touchdown is a rise over both
        carried = max(self._carried_n, self.grip.effective_target_n) if self.grip.regulates() else self._carried_n
        rise = self.grip.touchdown_rise(min(self.config.touchdown_rise_n,
                                            self.config.touchdown_rise_of_limit * self.force_limit_n))
        felt = est.touchdown and self._setting_down  # the wrist sensor only once slow: the arm's own speeding up and
        # slowing down with the object read as much as a touchdown
        if self.state is GraspState.PLACE and (felt or est.bump or est.value_n > carried + rise):
            # The object met the table before the move ended (it slipped in the fingers): brake and let go.
            self._enter(GraspState.RELEASE, now, f"touchdown: force rose to {est.value_n:.2f} N")
            self._brake(now)
            return
        if self._move_done() and not self._holding_lifted(now):
            self._advance_carry(now)

    def _holding_lifted(self, now: float) -> bool:
        """LIFT's move is done but the lifted hold (`hold_lifted_s`) has not run its time yet."""
        if self.state is not GraspState.LIFT or self.config.hold_lifted_s <= 0.0:
            return False
        self._lifted_since = now if self._lifted_since is None else self._lifted_since
        return now - self._lifted_since < self.config.hold_lifted_s

    def _set_down_end_m(self) -> float:
        """How far above the place height the set-down ends (m). After a slip the object sits lower in the fingers:
        by what the gripper's image measured, where it could; else by an unknown amount, so from higher, and on below
        the place height until the table is felt (where the gripper can feel it)."""
        c = self.config
        if not self.grip.slips:
            return 0.0
        if self._sink_known():
            return min(c.sink_gain * max(self._sunk_m, 0.0), c.slip_place_raise_m)
        return c.slip_place_raise_m - self.grip.set_down_below_m

    def _sink_known(self) -> bool:
        """The gripper's image measured how far the object sank in the fingers, within what its reading is trusted."""
        return self._sunk_m is not None and abs(self._sunk_m) <= self.config.sink_trusted_m

    def _set_down_note(self, end_m: float) -> str:
        """Why a set-down after a slip ends where it does (the state log's line)."""
        why = (f"the wrist image measured the object {1000 * self._sunk_m:.1f} mm lower in the fingers"
               if self._sink_known() else "how far the object sank in the fingers is not known")
        return f"set-down after a slip ends {100 * end_m:.1f} cm over the place height: {why}"

    def _advance_carry(self, now: float, note: str = "") -> None:
        """A carrying move is done: on to the next state, except that PLACE first sets down, slowly (and a
        grasp-and-hold test ends once lifted and held)."""
        if self.state is GraspState.LIFT and self.config.task is Task.GRASP_HOLD:
            self._enter(GraspState.DONE, now, f"held lifted for {self.config.hold_lifted_s:.1f} s")
            return
        if self.state is GraspState.PLACE and not self._setting_down:
            self._setting_down = True  # the guarded last stretch
            end_m = self._set_down_end_m()
            if self.grip.slips:
                self.events.append((now, "set-down", self._set_down_note(end_m)))
            self._start_move(self._above(self._place_pose, end_m), now, self.config.set_down_motion)
        else:
            self._enter(CARRY_NEXT[self.state], now, f"{self.state.value} done{note}")
