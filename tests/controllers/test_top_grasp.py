"""The top-down pick's state machine, on a stand-in inverse kinematics (the arm itself runs in tests/app)."""

from __future__ import annotations

import numpy as np

from controllers.grasp import GraspState, _yaw_of
from controllers.top_grasp import TopGraspConfig, TopGraspSequence
from sim_cell.interface import Pose, TopGrasp


def _ik_refusing(yaw_band: tuple[float, float]):  # noqa: ANN202 - an IK that fails for wrist yaws in a band
    def ik(pose: Pose, seed: np.ndarray) -> np.ndarray:
        yaw = _yaw_of(pose.orientation)
        if yaw_band[0] <= yaw <= yaw_band[1]:
            raise ValueError("out of reach")
        return np.full(7, 0.1 * pose.position[2])
    return ik


def test_symmetric_head_turns_half_a_turn_when_the_planned_wrist_angle_is_out_of_reach():
    grasp = TopGrasp(0.0, 0.0, 0.03, np.radians(80.0))
    seq = TopGraspSequence(_ik_refusing((np.radians(70), np.radians(90))), grasp, 0.05, 0.3, TopGraspConfig(),
                           np.zeros(7), 1 / 60)
    assert seq.state is GraspState.APPROACH, seq.failure_reason
    yaw = _yaw_of(seq._grasp.orientation)
    assert abs(abs(yaw - np.radians(80.0)) - np.pi) < 1e-6  # the same grasp, the head turned by 180 deg


def test_sequence_runs_through_every_state_and_grips_only_while_carrying():
    seq = TopGraspSequence(_ik_refusing((9.0, 9.0)), TopGrasp(0.0, 0.0, 0.03, 0.0), 0.05, 0.3, TopGraspConfig(),
                           np.zeros(7), 1 / 60)
    now, gripping = 0.0, {}
    while seq.state not in (GraspState.DONE, GraspState.FAILED) and now < 60.0:
        command = seq.tick(now)
        gripping[seq.state] = command.pressure_pa > 0
        now += 1 / 60
    assert seq.state is GraspState.DONE, seq.failure_reason
    order = [t.target for t in seq.transitions]
    assert order == [GraspState.APPROACH, GraspState.DESCEND, GraspState.GRIP, GraspState.LIFT, GraspState.HOLD,
                     GraspState.TRANSPORT, GraspState.PLACE, GraspState.RELEASE, GraspState.RETREAT, GraspState.DONE]
    assert gripping[GraspState.HOLD] and gripping[GraspState.TRANSPORT] and not gripping[GraspState.RETREAT]


def test_unreachable_grasp_fails_with_its_reason():
    seq = TopGraspSequence(_ik_refusing((-4.0, 4.0)), TopGrasp(0.0, 0.0, 0.03, 0.0), 0.05, 0.3, TopGraspConfig(),
                           np.zeros(7), 1 / 60)
    assert seq.state is GraspState.FAILED and "no path in approach" in seq.failure_reason
