"""One loop for every gripper: the same state machine, the same recording, plans from the overhead camera."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from app.run.inspect_rrd import read_recording, summarise
from app.run.loop import run_scenario
from app.run.scenario import load_scenario, scenario_path
from controllers.grasp import GraspStateMachine
from sim_cell.grippers import GRIPPERS
from tests.conftest import HANG_GUARD_S

STREAMS = {"world/gripper/palm", "world/gripper/tcp", "world/object", "cameras/overhead/rgb", "cameras/overhead/plan/rgb",
           "cameras/wrist/rgb", "force/true", "force/estimate", "force/limit", "grip/command", "grip/measured", "state",
           "plan/choice", "run/summary"}


def _run(gripper: str, tmp_path: Path, scenario: str = "pick-top") -> dict:
    rec = tmp_path / f"{gripper}.rrd"
    proc = subprocess.run([sys.executable, "-m", "app.cli", "run", scenario, "--gripper", gripper, "--json",
                           "--record", str(rec)], capture_output=True, text=True, timeout=HANG_GUARD_S)
    assert proc.returncode in (0, 1), proc.stderr
    return json.loads(proc.stdout)


@pytest.mark.parametrize(("gripper", "scenario"), [
    ("parallel", "pick-top"), pytest.param("jamming", "pick-top", marks=pytest.mark.slow),
    pytest.param("auto", "pick-top", marks=pytest.mark.slow),
    pytest.param("origami2", "pick-and-place", marks=pytest.mark.slow)])  # origami3: tests/e2e/test_default_scenario
def test_every_gripper_runs_the_same_loop_and_records_the_same_streams(gripper: str, scenario: str,
                                                                       tmp_path: Path) -> None:
    result = _run(gripper, tmp_path, scenario)
    assert result["outcome"] == "success", result["reason"]
    assert result["gripper"] in GRIPPERS and result["chosen_by"] == ("planner" if gripper == "auto" else "user")
    assert list(result["states"])[-1] == "done" and "grip" in result["states"] and "hold" in result["states"]
    assert result["force_limit_n"] is None or result["peak_force_true_n"] <= result["force_limit_n"]
    # nothing pulled on the object: no slip reported (the bed's set-down unloading its wrist sensor is the table)
    assert not [e for e in result["events"] if e[1] == "slip"], result["events"]
    assert (result["press_peak_n"] is not None) == (result["gripper"] == "jamming")  # only the bed presses ...
    if result["press_peak_n"] is not None:  # ... and its press settles within 15 % of its target (the plan's, 25 N at most)
        assert abs(result["press_peak_n"] / result["target_force_n"] - 1.0) <= 0.15, result["press_peak_n"]
    data = read_recording(Path(result["recording"]))
    assert STREAMS <= set(data), STREAMS - set(data)
    summary = summarise(Path(result["recording"]))
    assert summary.outcome == "success" and summary.gripper == result["gripper"]


def test_the_state_machine_is_one_class_for_every_gripper(monkeypatch: pytest.MonkeyPatch) -> None:
    seen = []
    init = GraspStateMachine.__init__

    def spy(self, cell, config, start, plan) -> None:  # noqa: ANN001
        seen.append((type(self), cell.gripper.name))
        init(self, cell, config, start, plan)

    monkeypatch.setattr(GraspStateMachine, "__init__", spy)
    scenario = load_scenario(scenario_path("pick-top"))
    for gripper in GRIPPERS:
        cell = dataclasses.replace(scenario.cell, gripper=gripper, object="test-flat-20")
        short = dataclasses.replace(scenario, cell=cell, max_sim_time_s=1.0)
        run_scenario(short, "", None)
    assert [g for _, g in seen] == list(GRIPPERS)
    assert {cls for cls, _ in seen} == {GraspStateMachine}


@pytest.mark.parametrize("gripper", ["origami3", "parallel"])
def test_the_grasp_follows_an_object_moved_before_the_first_overhead_frame(gripper: str) -> None:
    """The fixture places the object at its configured spot; moved 4 cm before the camera looks, the grasp goes
    where the camera saw it, not where the configuration (or the cell's object spec) says it is."""
    from sim_cell._pybullet import pb

    scenario = load_scenario(scenario_path("pick-and-place"))
    scenario = dataclasses.replace(scenario, cell=dataclasses.replace(scenario.cell, gripper=gripper))
    moved = {}

    def move(cell) -> None:  # noqa: ANN001 - the test's hand in the cell, before the plan
        body = cell._object
        pos, orn = pb.getBasePositionAndOrientation(body, physicsClientId=cell._client)
        target = (pos[0] - 0.04, pos[1] + 0.03, pos[2])
        pb.resetBasePositionAndOrientation(body, target, orn, physicsClientId=cell._client)
        moved["xy"] = np.array(target[:2])
        moved["spec"] = np.array(cell.object.start_pose.position[:2])

    result = run_scenario(scenario, "", None, before_plan=move)
    assert result.outcome == "success", result.reason
    assert np.linalg.norm(moved["xy"] - moved["spec"]) > 0.045  # the cell's object spec still says the old place


@pytest.mark.parametrize(("scenario_name", "gripper"), [
    ("pick-and-place", "origami3"), pytest.param("pick-and-place", "parallel", marks=pytest.mark.slow),
    pytest.param("pick-top", "jamming", marks=pytest.mark.slow)])  # the bed's physics is slow: CI's slow step
def test_the_executed_arm_path_stays_within_the_motion_limits(scenario_name: str, gripper: str,
                                                               monkeypatch: pytest.MonkeyPatch) -> None:
    """Not the commanded setpoints but the joints as the cell measured them, every control tick of a whole run:
    speed, acceleration and jerk within the moves' limits, with 10 % for the servo."""
    from controllers.motion import MotionLimits, executed_limits
    from sim_cell.world import SimCell

    path: list[np.ndarray] = []
    observe = SimCell.observe

    def recording(self, wrist: bool, overhead: bool, frames: bool = False, shot=None):  # noqa: ANN001, ANN202
        obs = observe(self, wrist, overhead, frames, shot)
        path.append(obs.arm_q.copy())
        return obs

    monkeypatch.setattr(SimCell, "observe", recording)
    scenario = load_scenario(scenario_path(scenario_name))
    scenario = dataclasses.replace(scenario, cell=dataclasses.replace(scenario.cell, gripper=gripper))
    result = run_scenario(scenario, "", None)
    assert result.outcome == "success", result.reason
    q = np.array(path[2:])  # from the first tick of the loop (the plan's frame and the tool change come first)
    velocity, acceleration, jerk = executed_limits(q, 1.0 / scenario.cell.control_hz)
    limits = MotionLimits()  # the fastest moves' limits; carrying, setting down and pressing are slower
    assert velocity <= 1.1 * limits.velocity_rad_s
    assert acceleration <= 1.1 * limits.acceleration_rad_s2
    assert jerk <= 1.1 * limits.jerk_rad_s3, f"executed jerk {jerk:.1f} rad/s^3"


def test_the_planner_steers_clear_of_grasps_that_failed() -> None:
    """Planned again with its first plan marked as failed, the jaws take another grasp; with every grasp that fits
    marked, nothing is left and the planner says why."""
    from app.run.loop import _choose
    from perception.grasp.choice import AVOID_RADIUS_M, AVOID_YAW_RAD, NothingToGrasp
    from sim_cell.world import SimCell

    scenario = load_scenario(scenario_path("pick-top"))
    with SimCell(dataclasses.replace(scenario.cell, gripper="parallel")) as cell:
        frame = cell.observe(wrist=False, overhead=True).overhead
        first = _choose(cell, scenario, "parallel", False, frame=frame).plan
        second = _choose(cell, scenario, "parallel", False, (first,), frame).plan
        turn = abs((first.yaw_rad - second.yaw_rad + np.pi / 2) % np.pi - np.pi / 2)
        assert np.hypot(first.x_m - second.x_m, first.y_m - second.y_m) >= AVOID_RADIUS_M or turn >= AVOID_YAW_RAD
        tried = [first, second]
        with pytest.raises(NothingToGrasp, match="tried and failed"):
            for _ in range(40):
                tried.append(_choose(cell, scenario, "parallel", False, tuple(tried), frame).plan)


@pytest.mark.slow
def test_a_grasp_that_closed_on_nothing_is_planned_again_on_a_fresh_frame() -> None:
    """The test's hand moves the object 8 cm along x while the arm approaches it (along y an arm of the L stayed
    under the jaws): the jaws close on nothing, the machine
    lets go, goes home out of the camera's view and plans again; the second grasp follows the object and places it."""
    from sim_cell._pybullet import pb

    scenario = load_scenario(scenario_path("pick-top"))
    scenario = dataclasses.replace(scenario, cell=dataclasses.replace(scenario.cell, gripper="parallel"))

    def hand(cell) -> None:  # noqa: ANN001 - the test's hand in the cell, once, during the approach
        step = cell.step

        def stepping() -> None:
            step()
            if cell._sim_time >= 1.0 and not cell.__dict__.get("moved"):
                pos, orn = pb.getBasePositionAndOrientation(cell._object, physicsClientId=cell._client)
                pb.resetBasePositionAndOrientation(cell._object, (pos[0] + 0.08, pos[1], pos[2]), orn,
                                                   physicsClientId=cell._client)
                cell.moved = True
        cell.step = stepping

    result = run_scenario(scenario, "", None, before_plan=hand)
    assert result.attempts == 2 and len(result.regrasps) == 1
    assert "closed on nothing" in result.regrasps[0]
    assert list(result.states)[:4] == ["approach", "descend", "grip", "regrasp"]
    assert result.outcome == "success", result.reason


def test_a_grasp_and_hold_run_holds_the_object_lifted_for_its_time_and_ends_there() -> None:
    """The seed's Grasp-and-Hold test through the one loop (what `eval planner` runs): one grasp, lifted and held for
    `hold_lifted_s`, then done with the object still in the jaws; judged held, with no placement asked."""
    from controllers.grasp import Task

    scenario = load_scenario(scenario_path("pick-top"))
    grasp = dataclasses.replace(scenario.grasp, task=Task.GRASP_HOLD, hold_lifted_s=2.0, attempts=1)
    scenario = dataclasses.replace(scenario, cell=dataclasses.replace(scenario.cell, gripper="parallel"), grasp=grasp)
    result = run_scenario(scenario, "", None)
    assert result.outcome == "success", result.reason
    assert result.held_lifted and not result.dropped and "held lifted" in result.reason
    assert list(result.states)[-2:] == ["lift", "done"] and "transport" not in result.states
    assert result.states["lift"] >= 2.0


def test_the_centroid_baseline_grasps_at_the_masks_centroid_unrotated() -> None:
    """`planner.grasp_at: centroid` (the seed's baseline in `eval planner`): the bed's plan sits on the object mask's
    centroid with the rectangle's angle 0, where the ranker's best on the L is elsewhere."""
    from app.run.loop import _choose
    from perception.grasp import planner
    from perception.grasp.choice import GraspAt, PlannerConfig
    from sim_cell.world import SimCell

    scenario = load_scenario(scenario_path("pick-top"))
    with SimCell(dataclasses.replace(scenario.cell, gripper="jamming")) as cell:
        frame = cell.observe(wrist=False, overhead=True).overhead
        best = _choose(cell, scenario, "jamming", False, frame=frame).candidates["jamming"]
        centroid = dataclasses.replace(scenario, planner=PlannerConfig(GraspAt.CENTROID))
        base = _choose(cell, centroid, "jamming", False, frame=frame).candidates["jamming"]
    mask = planner.prepare(frame, planner.TABLE_RGB).mask
    ys, xs = np.nonzero(mask)
    assert (base.rect.cx, base.rect.cy, base.rect.angle_rad) == pytest.approx((xs.mean(), ys.mean(), 0.0))
    assert np.hypot(best.rect.cx - base.rect.cx, best.rect.cy - base.rect.cy) > 2.0


@pytest.mark.parametrize(("gripper", "seed"), [
    ("origami3", 3),  # an 18 mm slip of the grip OriGripNet holds
    ("parallel", 2),  # a 26 mm slip of the small box in the jaws held at 3.5 N (its 4 N limit); at seed 0 the same pull
    # slid it out of them (dropped, as 2 of the bench's 10 pulled runs are)
    pytest.param("jamming", 0, marks=pytest.mark.slow)])
def test_a_pull_on_the_held_object_is_seen_as_a_slip_and_answered(gripper: str, seed: int) -> None:
    """A pull on the lifted object (the cell's disturbance, truth), the one `bench slip` gives its gripper, makes it
    slip; the gripper's own signals see it within the bench's window and the controller answers (the grip target
    raised, or already at its top)."""
    from app.run.judge import PULL_WINDOW_S
    from app.run.slip_bench import CASES, PULL_S
    from sim_cell.disturbance import PullConfig

    scenario_name, pull_n = next((name, pull) for g, name, pull in CASES if g == gripper)
    scenario = load_scenario(scenario_path(scenario_name))
    cell = dataclasses.replace(scenario.cell, gripper=gripper, seed=seed, pull=PullConfig(force_n=pull_n, duration_s=PULL_S))
    result = run_scenario(dataclasses.replace(scenario, cell=cell), "", None)
    assert result.pulled_at_s is not None and result.slipped_m > 0.002  # truth: it did slip
    seen = [e for e in result.events if e[1] == "slip" and 0 <= e[0] - result.pulled_at_s <= PULL_WINDOW_S]
    assert seen, result.events
    assert "raised to" in seen[0][2] or "already at" in seen[0][2]
    if gripper != "jamming":  # the bed cannot squeeze harder; the others hold on and place it
        assert result.outcome == "success", result.reason


@pytest.mark.parametrize("gripper", list(GRIPPERS))
def test_at_home_the_overhead_camera_sees_the_object_and_no_part_of_the_robot(gripper: str) -> None:
    """The planner's frame is taken with the arm at home: the head must be out of the camera's view. At the old home
    the jamming bed's pins filled 739 pixels at the image's top, the planner took them for part of the object, and
    its grasps on a random_urdfs object landed 6 cm from where the trial cell's went on the same pose."""
    from perception.grasp import planner
    from sim_cell import cameras
    from sim_cell._pybullet import pb
    from sim_cell.world import SimCell

    scenario = load_scenario(scenario_path("pick-top"))
    with SimCell(dataclasses.replace(scenario.cell, gripper=gripper)) as cell:
        frame = cell.observe(wrist=False, overhead=True).overhead
        seen = np.unique(cameras.segmentation(pb, cell._client, cell.config.overhead, *cell._overhead_view()))
        true_mask = cell.true_overhead_mask()
        assert set(seen.tolist()) == {cell._table_look, cell._object}  # the table as drawn, and the object
    mask = planner.prepare(frame, planner.TABLE_RGB).mask
    assert (mask & ~true_mask).sum() <= 0.05 * true_mask.sum()


@pytest.mark.slow  # a jamming bed run (13 s here)
def test_a_bed_press_at_rest_short_of_its_target_presses_on_to_it() -> None:
    """random_urdfs/668 at the evaluation's first pose, a wide flat top: every pin meets it at once and the first
    press comes to rest well under its 25 N; the press goes on slowly from rest and ends within 15 % of its target."""
    import re

    from app.planner.evaluation import EvalJob, eval_scenario

    result = run_scenario(eval_scenario(EvalJob("random_urdfs/668/668.urdf", trial=0, hold_s=0.5), "jamming_learning"),
                          "", None)
    presses = [text for _, kind, text in result.events if kind == "press"]
    at_rest = [float(m.group(1)) for t in presses if (m := re.match(r"press at rest read ([\d.]+) N", t))]
    assert at_rest and at_rest[0] < 0.85 * result.target_force_n, presses  # the case this is about
    assert len(at_rest) <= 2, presses  # three presses at most
    assert abs(result.press_peak_n - result.target_force_n) <= 0.15 * result.target_force_n, presses
