"""The run's judge: ground-truth bookkeeping for the outcome (peak force, drops, the carry, contact detection's truth).

Only the judge reads the simulator's truth; nothing here reaches the controller or the estimators."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from controllers.grasp import GraspState
from perception.force.dataset import CONTACT_FORCE_N
from perception.force.keypoints import quat_matrix
from perception.force.sources import ForceEstimate
from sim_cell.interface import Observation

__all__ = ["LET_GO_ABOVE_M", "PULL_WINDOW_S", "TOUCH_FORCE_N", "Tracker"]

LET_GO_ABOVE_M = 0.02  # (m) an object the place let go of with its lowest point higher than this over the table was
# dropped, not placed: the fingers let go 4 to 5 mm over it at the place height
PULL_WINDOW_S = 1.0  # a pull's slip is the object's motion against the gripper within this long of its start (s)
TOUCH_FORCE_N = 0.01  # the fingers touch the object when the true force exceeds this (N): contact detection's truth.
# The force data set's 0.1 N (seed 000's objects, gripped at newtons) would call a 0.13 N grip on a wafer 'no contact'.


@dataclass
class Tracker:
    """Ground-truth bookkeeping for the outcome: peak force, drops, pressure range."""

    peak_force_n: float = 0.0
    overshoot: float = 0.0  # largest (true force / target - 1) from contact to release
    contact: dict[str, int] = field(default_factory=lambda: {"tp": 0, "fp": 0, "tn": 0, "fn": 0})
    contact_data_set: dict[str, int] = field(default_factory=lambda: {"tp": 0, "fp": 0, "tn": 0, "fn": 0})
    p_min: float = np.inf
    p_max: float = -np.inf
    carry_offset_m: float | None = None
    dropped: bool = False
    carried_offset_m: np.ndarray | None = None  # the object's centre less the tool's, in xy, as the lift began (judge only)
    pull_local_m: np.ndarray | None = None  # the object's position in the tool frame as the pull began (judge only)
    slipped_m: float | None = None  # how far the object moved against the gripper within a second of the pull (m)
    sank_in_grip_m: float | None = None  # the most the object sank in the grip while carried, any grasp (m): its drop
    # against the tool since the lift began (a swing about a two-plate grip's axis moves its centre, not this)
    held_lifted: bool | None = None  # still in the grip as the lift (and its hold) ended (None: it never ended)
    closed_at_n: float | None = None  # the push as the grip command first came on (the bed: its press as it jammed,
    # measured at the wrist whatever the loop estimated it from), this grasp
    let_go_clearance_m: float | None = None  # the object's lowest point over the table as the place let it go (m)
    last_state: GraspState | None = None

    def new_grasp(self) -> None:
        """A regrasp: the carry is judged afresh (the failed grasp's lift left the object on or near the table)."""
        self.carry_offset_m, self.carried_offset_m, self.dropped = None, None, False
        self.held_lifted, self.closed_at_n, self.let_go_clearance_m = None, None, None

    def track_pull(self, obs: Observation, pulled_at_s: float | None) -> None:
        """The object's motion in the tool frame from the pull on (truth: it judges whether a slip was induced)."""
        if pulled_at_s is None or obs.stamp_s > pulled_at_s + PULL_WINDOW_S:
            return
        local = _in_tool(obs)
        if self.pull_local_m is None:
            self.pull_local_m, self.slipped_m = local, 0.0
        self.slipped_m = max(self.slipped_m or 0.0, float(np.linalg.norm(local - self.pull_local_m)))

    def update(self, obs: Observation, state: GraspState, command: float, measured: float, est: ForceEstimate,
               target_n: float) -> None:
        self.peak_force_n = max(self.peak_force_n, obs.load_cell_force_n)
        if command > 0.0 and self.closed_at_n is None:  # a head's push is what its wrist sensor reads (0.1 N noise,
            # the object's and the table's share alike: its press target's measure); a hand's, the load cell's
            self.closed_at_n = obs.head.wrist_force_n if obs.head is not None else obs.load_cell_force_n
        if state in (GraspState.HOLD, GraspState.LIFT, GraspState.TRANSPORT, GraspState.PLACE) and target_n > 0:
            self.overshoot = max(self.overshoot, obs.load_cell_force_n / target_n - 1.0)
        for counts, threshold in ((self.contact, TOUCH_FORCE_N), (self.contact_data_set, CONTACT_FORCE_N)):
            truth = obs.load_cell_force_n > threshold
            counts[("t" if truth == est.contact else "f") + ("p" if est.contact else "n")] += 1
        self.p_min = min(self.p_min, measured, command)
        self.p_max = max(self.p_max, measured, command)
        gap = obs.tcp_pose.position[2] - obs.object_pose.position[2]  # truth: judging a drop
        if state is GraspState.LIFT and self.carry_offset_m is None:
            self.carry_offset_m = gap
            # truth: where the object sits against the tool, to judge where it ends
            self.carried_offset_m = np.array(obs.object_pose.position[:2]) - np.array(obs.tcp_pose.position[:2])
        if state in (GraspState.LIFT, GraspState.TRANSPORT) and self.carry_offset_m is not None:
            self.dropped |= abs(gap - self.carry_offset_m) > 0.03
            self.sank_in_grip_m = max(self.sank_in_grip_m or 0.0, gap - self.carry_offset_m)  # a slip really happened
        if self.last_state is GraspState.LIFT and state in (GraspState.TRANSPORT, GraspState.DONE):
            self.held_lifted = not self.dropped
        self.last_state = state


def _in_tool(obs: Observation) -> np.ndarray:
    """The object's position in the tool frame (m). Truth: only the judge reads it."""
    rot = quat_matrix(obs.tcp_pose.orientation)  # truth: the object against the gripper
    return rot.T @ (np.array(obs.object_pose.position) - np.array(obs.tcp_pose.position))
