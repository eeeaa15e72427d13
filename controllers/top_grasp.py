"""The top-down pick and place for the jamming and parallel-jaw heads, from a planned grasp.

Approach above the planned rectangle, go down slowly to the head's grasp height (the jamming bed
presses its pins onto the object and the table; the jaws straddle it), grip (jam, or close under
the force limit) and wait for it to set, lift and hold, carry, set down, let go, retreat. Every
move is one jerk-limited Ruckig move in joint space; every state has a timeout.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from controllers.grasp import GraspState, Transition, symmetric_yaw, top_down
from controllers.motion import JointMove, MotionError, MotionLimits, Setpoint
from sim_cell.interface import ArmSetpoint, Command, Pose, TopGrasp


@dataclass(frozen=True)
class TopGraspConfig:
    """A top-down pick and place."""

    place_xy_m: tuple[float, float] = (0.0, 0.22)  # where the object goes (m, world)
    approach_height_m: float = 0.10  # head above its grasp height before going down (m)
    lift_height_m: float = 0.12  # (m)
    hold_s: float = 1.0  # held still after the lift (s)
    release_s: float = 0.6  # time to let go (s)
    place_above_m: float = 0.004  # set down this far above the grasp height (m)
    grip_command_pa: float = 1.0  # the grip command while gripping (above zero: grip)
    motion: MotionLimits = field(default_factory=MotionLimits)
    carry_motion: MotionLimits = field(
        default_factory=lambda: MotionLimits(velocity_rad_s=0.8, acceleration_rad_s2=1.5, jerk_rad_s3=8.0))
    descend_motion: MotionLimits = field(  # slow, for the press onto the object
        default_factory=lambda: MotionLimits(velocity_rad_s=0.25, acceleration_rad_s2=1.0, jerk_rad_s3=6.0))
    timeout_s: float = 8.0  # the longest any state may last (s)


class TopGraspSequence:
    """The state machine of one top-down pick: `tick` once per control period."""

    def __init__(self, ik, grasp: TopGrasp, grasp_z_m: float, grip_s: float, config: TopGraspConfig,  # noqa: ANN001
                 start_q: np.ndarray, dt_s: float, now_s: float = 0.0) -> None:
        self._ik = ik  # (Pose, seed q) -> q; ValueError when out of reach
        self.config = config
        self.grip_s = grip_s
        self.dt_s = dt_s
        self.state = GraspState.APPROACH
        self.transitions: list[Transition] = []
        self.failure_reason = ""
        self._setpoint = Setpoint(start_q.copy(), np.zeros(len(start_q)), np.zeros(len(start_q)))
        self._move: JointMove | None = None
        self._entered_s = now_s
        self._grasp, self._place = self._reachable_poses(grasp, grasp_z_m)
        self._enter(GraspState.APPROACH, now_s, "start")

    def _reachable_poses(self, grasp: TopGrasp, z_m: float) -> tuple[Pose, Pose]:
        """Grasp and place poses at the planned yaw or, both heads being symmetric, turned by 180 deg:
        the first whose approach, grasp and place the arm reaches (the IK fails near some wrist angles)."""
        c = self.config
        wrapped = symmetric_yaw(grasp.yaw_rad)
        for yaw in (wrapped, wrapped + np.pi):
            pick = top_down(np.array([grasp.x_m, grasp.y_m, z_m]), yaw, wrap=False)
            place = top_down(np.array([*c.place_xy_m, z_m + c.place_above_m]), yaw, wrap=False)
            try:
                for pose in (self._above(pick, c.approach_height_m), pick, self._above(place, c.lift_height_m), place):
                    self._ik(pose, self._setpoint.q)
            except ValueError:
                continue
            return pick, place
        return pick, place  # neither: the first move fails with its reason

    def _above(self, pose: Pose, dz: float) -> Pose:
        return Pose((pose.position[0], pose.position[1], pose.position[2] + dz), pose.orientation)

    def _enter(self, state: GraspState, now: float, reason: str) -> None:
        self.transitions.append(Transition(now, self.state, state, reason))
        self.state, self._entered_s, self._move = state, now, None
        c = self.config
        moves = {
            GraspState.APPROACH: (self._above(self._grasp, c.approach_height_m), c.motion),
            GraspState.DESCEND: (self._grasp, c.descend_motion),
            GraspState.LIFT: (self._above(self._grasp, c.lift_height_m), c.carry_motion),
            GraspState.TRANSPORT: (self._above(self._place, c.lift_height_m), c.carry_motion),
            GraspState.PLACE: (self._place, c.descend_motion),
            GraspState.RETREAT: (self._above(self._place, c.approach_height_m), c.motion),
        }
        if state in moves:
            target, limits = moves[state]
            try:
                q = self._ik(target, self._setpoint.q)
            except ValueError as err:
                self.fail(now, f"no path in {state.value}: {err}")
                return
            self._move = JointMove(self._setpoint, q, limits, self.dt_s)

    def fail(self, now: float, reason: str) -> None:
        self.failure_reason = reason
        self._enter(GraspState.FAILED, now, reason)

    @property
    def gripping(self) -> bool:
        return self.state in (GraspState.GRIP, GraspState.LIFT, GraspState.HOLD, GraspState.TRANSPORT,
                              GraspState.PLACE)

    def tick(self, now: float) -> Command:
        """This tick's arm setpoint and grip command."""
        arm = self._advance(now)
        if self.state not in (GraspState.DONE, GraspState.FAILED):
            self._guard(now)
            if self.state not in (GraspState.DONE, GraspState.FAILED) and now - self._entered_s > self.config.timeout_s:
                self.fail(now, f"timeout in {self.state.value}")
        return Command(arm=arm, pressure_pa=self.config.grip_command_pa if self.gripping else 0.0)

    def _advance(self, now: float) -> ArmSetpoint:
        if self._move is not None:
            try:
                self._setpoint = self._move.update()
            except MotionError as err:
                self.fail(now, f"motion failed: {err}")
        return ArmSetpoint(self._setpoint.q.copy(), self._setpoint.qd.copy())

    def _guard(self, now: float) -> None:
        done = self._move is not None and self._move.finished
        waited = now - self._entered_s
        after_move = {GraspState.APPROACH: (GraspState.DESCEND, "above the grasp"),
                      GraspState.DESCEND: (GraspState.GRIP, "at the grasp height"),
                      GraspState.LIFT: (GraspState.HOLD, "lifted"),
                      GraspState.TRANSPORT: (GraspState.PLACE, "above the place"),
                      GraspState.PLACE: (GraspState.RELEASE, "set down"),
                      GraspState.RETREAT: (GraspState.DONE, "retreated")}
        timed = {GraspState.GRIP: (self.grip_s, GraspState.LIFT, "gripped"),
                 GraspState.HOLD: (self.config.hold_s, GraspState.TRANSPORT, "held"),
                 GraspState.RELEASE: (self.config.release_s, GraspState.RETREAT, "let go")}
        if self.state in after_move and done:
            target, why = after_move[self.state]
            self._enter(target, now, why)
        elif self.state in timed and waited >= timed[self.state][0]:
            _, target, why = timed[self.state]
            self._enter(target, now, why)
