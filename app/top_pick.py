"""`gripcell run --gripper auto|jamming|parallel`: plan on the overhead image, then pick and place with the arm.

With `auto` the planner scores both grippers' rectangles and mounts the one whose best grasp
is the more likely to hold (its calibrated confidence); the object is then picked up by that
head on the arm, held, carried to the place position and set down. Truth (the object's pose)
only judges the outcome: lifted, not dropped, placed within tolerance.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from app.planner_data import GRIPPER_NAMES, TABLE_RGB
from controllers.grasp import GraspState
from controllers.top_grasp import TopGraspConfig, TopGraspSequence
from perception.force.keypoints import quat_matrix

PLACE_TOLERANCE_M = 0.03
MAX_SIM_S = 30.0


@dataclass
class TopPickResult:
    """What a top-down pick reports."""

    scenario: str
    object: str
    gripper: str  # the head used
    chosen_by: str  # "auto" (the planner's choice) or "user"
    confidence: dict[str, float]  # calibrated P(success) of each gripper's best rectangle
    outcome: str  # "success" or "failure"
    reason: str
    lifted: bool
    dropped: bool
    placed_error_m: float | None
    plan_s: float
    sim_time_s: float
    wall_time_s: float
    states: dict[str, float]
    recording: str | None

    def to_json(self) -> dict:
        return asdict(self)


def _plan(object_name: str, seed: int, grippers: tuple[str, ...]):  # noqa: ANN202 - (frame, scene, ranked, plan_s)
    from perception.grasp import planner
    from perception.grasp.training import load_weights
    from sim_cell.grasp_trial import GraspTrialCell, TrialConfig

    models = load_weights(grippers)
    with GraspTrialCell(TrialConfig(object=object_name, seed=seed)) as cell:
        frame, _ = cell.overhead()
    start = time.perf_counter()
    scene = planner.prepare(frame, TABLE_RGB)
    ranked = {g: planner.rank(scene, g, models[g]) for g in grippers}
    return frame, scene, ranked, time.perf_counter() - start


def run_top_pick(object_name: str, gripper: str, seed: int, record: Path | None,
                 config: TopGraspConfig | None = None) -> TopPickResult:
    """Plan, mount the chosen head, pick, hold, place; the result and (optionally) a recording."""
    from app.recorder import TopPickRecorder
    from perception.grasp import planner
    from sim_cell.grasp_trial import TrialConfig
    from sim_cell.top_cell import TopPickCell

    config = config or TopGraspConfig()
    wall = time.perf_counter()
    grippers = GRIPPER_NAMES if gripper == "auto" else (gripper,)
    frame, scene, ranked, plan_s = _plan(object_name, seed, grippers)
    if not scene.mask.any():
        raise ValueError(f"{object_name}: no object in the overhead image")
    choice = planner.choose(list(ranked.values()))
    grasp = planner.to_grasp(scene, choice.rects[0], choice.gripper)
    with TopPickCell(TrialConfig(object=object_name, seed=seed), choice.gripper) as cell:
        lo, hi = cell.aabb()
        recorder = None
        if record is not None:
            recorder = TopPickRecorder(record, f"{object_name}: {choice.gripper} ({'auto' if gripper == 'auto' else 'user'})",
                                       (hi - lo) / 2, cell.head.half_extents_m)
            recorder.log_plan(frame.rgb, {g: list(zip(r.rects, r.scores)) for g, r in ranked.items()}, frame.depth,
                              (*config.place_xy_m, 0.0))
        cell.prepare(grasp)
        grasped = _in_object_frame(cell.object_pose(), np.array([grasp.x_m, grasp.y_m, grasp.top_z_m]))
        seq = TopGraspSequence(cell.inverse_kinematics, grasp, cell.head.bottom_z(grasp), cell.head.grip_s, config,
                               cell.arm_q(), cell.control_dt_s)
        lifted, dropped, tick, logged = False, False, 0, 0
        overhead_every = round(0.2 / cell.control_dt_s)
        while seq.state not in (GraspState.DONE, GraspState.FAILED) and cell.sim_time_s < MAX_SIM_S:
            command = seq.tick(cell.sim_time_s)
            cell.act(command)
            cell.step()
            tick += 1
            z = cell.object_z() - cell.settled_z
            if seq.state in (GraspState.HOLD, GraspState.TRANSPORT):
                lifted |= z > 0.5 * config.lift_height_m
                dropped |= lifted and z < 0.25 * config.lift_height_m
            if recorder is not None:
                recorder.log_tick(tick, cell.sim_time_s, cell.tcp_pose(), cell.object_pose(), command.pressure_pa,
                                  cell.camera().rgb if tick % overhead_every == 0 else None)
                for t in seq.transitions[logged:]:
                    recorder.log_transition(t)
                logged = len(seq.transitions)
        for _ in range(int(0.5 / cell.control_dt_s)):  # let it come to rest
            cell.step()
        end = cell.object_pose()
        # the head carries the grasped point to the goal: judge where that point of the object ended
        point = _in_world(end, grasped)
        placed = float(np.linalg.norm(point[:2] - np.array(config.place_xy_m)))
        resting = abs(end.position[2] - cell.settled_z) < 0.02
        result = _judge(object_name, gripper, choice, ranked, seq, lifted, dropped, placed, resting, plan_s, cell.sim_time_s,
                        time.perf_counter() - wall, record)
        if recorder is not None:
            recorder.close(result.to_json())
    return result


def _in_object_frame(pose, point: np.ndarray) -> np.ndarray:  # noqa: ANN001 - a Pose
    """A world point in the object's frame."""
    return quat_matrix(pose.orientation).T @ (point - np.array(pose.position))


def _in_world(pose, local: np.ndarray) -> np.ndarray:  # noqa: ANN001 - a Pose
    """A point of the object's frame in the world."""
    return np.array(pose.position) + quat_matrix(pose.orientation) @ local


def _judge(object_name, gripper, choice, ranked, seq, lifted, dropped, placed, resting, plan_s, sim_s, wall_s,  # noqa: ANN001
           record) -> TopPickResult:  # noqa: ANN001
    reasons = []
    if seq.state is GraspState.FAILED:
        reasons.append(seq.failure_reason)
    if not lifted:
        reasons.append("the object did not come up with the head")
    elif dropped:
        reasons.append("the object dropped while carried")
    elif not (placed <= PLACE_TOLERANCE_M and resting):
        reasons.append(f"the object ended {placed * 100:.1f} cm from the goal{'' if resting else ', not on the table'}")
    states: dict[str, float] = {}
    for a, b in zip(seq.transitions, seq.transitions[1:] + [None]):
        end = b.stamp_s if b is not None else sim_s
        states[a.target.value] = states.get(a.target.value, 0.0) + end - a.stamp_s
    return TopPickResult(
        scenario="top-pick", object=object_name, gripper=choice.gripper, chosen_by="auto" if gripper == "auto" else "user",
        confidence={g: r.confidence for g, r in ranked.items()}, outcome="failure" if reasons else "success",
        reason="; ".join(reasons) if reasons else f"picked with the {choice.gripper} gripper and placed within tolerance",
        lifted=lifted, dropped=dropped, placed_error_m=placed, plan_s=plan_s, sim_time_s=sim_s, wall_time_s=wall_s,
        states=states, recording=str(record) if record else None)
