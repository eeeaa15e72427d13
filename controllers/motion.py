"""Jerk-limited arm motion with Ruckig: one Ruckig/InputParameter/OutputParameter set per move."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated

import numpy as np
from ruckig import ControlInterface, InputParameter, OutputParameter, Result, Ruckig, Trajectory

from sim_cell.bounds import Bounds

# No move may ask more of a joint than the arm's own limits, the defaults below
ArmVelocity = Annotated[float, Bounds(0.0, 1.2, low_open=True)]  # (rad/s)
ArmAcceleration = Annotated[float, Bounds(0.0, 3.0, low_open=True)]  # (rad/s^2)
ArmJerk = Annotated[float, Bounds(0.0, 15.0, low_open=True)]  # (rad/s^3)


@dataclass(frozen=True)
class MotionLimits:
    """Joint-space limits for every arm move."""

    velocity_rad_s: ArmVelocity = 1.2  # per joint (rad/s)
    acceleration_rad_s2: ArmAcceleration = 3.0  # per joint (rad/s^2)
    jerk_rad_s3: ArmJerk = 15.0  # per joint (rad/s^3)


@dataclass(frozen=True)
class Setpoint:
    """One tick of a move: position, velocity, acceleration (rad, rad/s, rad/s^2)."""

    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray


class MotionError(RuntimeError):
    """Ruckig refused or failed a move."""


class JointMove:
    """A single online jerk-limited move, updated once per control tick.

    Made as a move to a joint target, or by `JointMove.brake` as a stop from any moving state."""

    def __init__(self, start: Setpoint, target_q: np.ndarray, limits: MotionLimits, dt_s: float) -> None:
        self._setup(start, limits, dt_s)
        self._inp.target_position = list(target_q)
        self.target_q = np.array(target_q, dtype=float)

    @classmethod
    def brake(cls, start: Setpoint, limits: MotionLimits, dt_s: float) -> JointMove:
        """A jerk-limited stop from `start` (rad, rad/s, rad/s^2): Ruckig's velocity interface to zero
        velocity and acceleration, ending at rest wherever braking takes it; `target_q` is that rest (rad)."""
        move = cls.__new__(cls)
        move._setup(start, limits, dt_s)
        move._inp.control_interface = ControlInterface.Velocity
        # The rest position is known before the first tick: the same calculation update() makes online.
        trajectory = Trajectory(len(start.q))
        result = move._otg.calculate(move._inp, trajectory)
        if result not in (Result.Working, Result.Finished):
            raise MotionError(f"Ruckig failed to plan a brake: {result}")
        move.target_q = np.array(trajectory.at_time(trajectory.duration)[0], dtype=float)
        return move

    def _setup(self, start: Setpoint, limits: MotionLimits, dt_s: float) -> None:
        """The move's one Ruckig/InputParameter/OutputParameter set, from `start` to rest, and its bookkeeping."""
        dof = len(start.q)
        self._otg = Ruckig(dof, dt_s)
        self._inp = InputParameter(dof)
        self._out = OutputParameter(dof)
        self._inp.current_position = list(start.q)
        self._inp.current_velocity = list(start.qd)
        self._inp.current_acceleration = list(start.qdd)
        self._inp.target_velocity = [0.0] * dof
        self._inp.target_acceleration = [0.0] * dof
        self._inp.max_velocity = [limits.velocity_rad_s] * dof
        self._inp.max_acceleration = [limits.acceleration_rad_s2] * dof
        self._inp.max_jerk = [limits.jerk_rad_s3] * dof
        self.limits = limits
        self.dt_s = dt_s
        self.finished = False
        self.duration_s: float | None = None
        self.history: list[Setpoint] = [start]  # every setpoint sent, for checks and plots

    def update(self) -> Setpoint:
        """The next setpoint; raises MotionError if Ruckig reports anything but Working/Finished."""
        if self.finished:
            zero = np.zeros_like(self.target_q)
            return Setpoint(self.target_q.copy(), zero, zero.copy())
        result = self._otg.update(self._inp, self._out)
        if result not in (Result.Working, Result.Finished):
            raise MotionError(f"Ruckig failed: {result}")
        if self.duration_s is None:
            self.duration_s = float(self._out.trajectory.duration)
        setpoint = Setpoint(
            np.array(self._out.new_position), np.array(self._out.new_velocity), np.array(self._out.new_acceleration)
        )
        self._out.pass_to_input(self._inp)
        self.history.append(setpoint)
        self.finished = result == Result.Finished
        return setpoint


def executed_limits(q: np.ndarray, dt_s: float) -> tuple[float, float, float]:
    """Peak |velocity|, |acceleration| and |jerk| (rad/s, rad/s^2, rad/s^3) over all joints of a sampled
    joint path `q` (T, dof) taken every `dt_s` (s), from its first, second and third finite differences.

    What the arm was actually sent, whatever produced it; a path too short for a difference gives 0 there."""
    q = np.asarray(q, dtype=float)
    peaks = []
    for order in (1, 2, 3):
        diff = np.diff(q, n=order, axis=0) / dt_s**order
        peaks.append(float(np.abs(diff).max()) if diff.size else 0.0)
    return peaks[0], peaks[1], peaks[2]
