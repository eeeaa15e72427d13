"""No truth in the loop: each path run with the truth fields of every `Observation` scrubbed, before the force
pipeline and the state machine see them, gives the same commands tick for tick as with them. Only the judge
(the run's result) still reads the truth."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from app.run import loop
from app.run.loop import run_scenario
from app.run.scenario import load_scenario, scenario_path
from controllers.grasp import GraspStateMachine
from sim_cell.interface import Observation, Pose

NAN_POSE = Pose((np.nan, np.nan, np.nan), (np.nan, np.nan, np.nan, np.nan))


def scrubbed(obs: Observation) -> Observation:
    """The observation without its truth: true force, object pose, true joint angles and markers."""
    return dataclasses.replace(obs, load_cell_force_n=np.nan, object_pose=NAN_POSE,
                               finger_q=np.full_like(obs.finger_q, np.nan), finger_qd=np.full_like(obs.finger_qd, np.nan),
                               markers_m=None)


class _Blind:
    """A force pipeline that only ever sees scrubbed observations."""

    def __init__(self, inner) -> None:  # noqa: ANN001
        self.inner = inner

    def update(self, obs: Observation, command: float):  # noqa: ANN201
        return self.inner.update(scrubbed(obs), command)


def _commands(scenario_name: str, gripper: str, force_source: str, blind: bool, monkeypatch: pytest.MonkeyPatch,
              obj: str | None = None) -> list:
    commands: list[tuple[float, np.ndarray | None]] = []
    tick = GraspStateMachine.tick

    def recording(self, obs, estimate):  # noqa: ANN001, ANN202
        command = tick(self, scrubbed(obs) if blind else obs, estimate)
        commands.append((command.grip, None if command.arm is None else command.arm.q.copy()))
        return command

    make = loop.make_pipeline
    with monkeypatch.context() as m:
        m.setattr(GraspStateMachine, "tick", recording)
        if blind:
            m.setattr(loop, "make_pipeline", lambda *a, **k: _Blind(make(*a, **k)))
        scenario = load_scenario(scenario_path(scenario_name))
        scenario = dataclasses.replace(scenario, force_source=force_source, cell=dataclasses.replace(
            scenario.cell, gripper=gripper, object=obj or scenario.cell.object))
        result = run_scenario(scenario, "", None)
    assert result.outcome == "success", result.reason  # the judge still has the truth
    return commands


@pytest.mark.parametrize(("scenario_name", "gripper", "force_source", "obj"), [
    pytest.param("pick-top", "parallel", "oracle", None, marks=pytest.mark.slow),  # a rigid head runs on its own sensors
    pytest.param("pick-top", "jamming", "oracle", None, marks=pytest.mark.slow),  # the bed's physics is slow
    pytest.param("pick-and-place", "origami3", "origripnet", None, marks=pytest.mark.slow),
    pytest.param("pick-top", "jamming", "lstm", None, marks=pytest.mark.slow),  # the bed's press on the images
    pytest.param("pick-and-place", "origami3", "lstm", "soft-sponge", marks=pytest.mark.slow)])  # a deformable grip
def test_every_path_gives_the_same_commands_without_the_truth(scenario_name: str, gripper: str, force_source: str,
                                                               monkeypatch: pytest.MonkeyPatch, obj: str | None) -> None:
    seen = _commands(scenario_name, gripper, force_source, False, monkeypatch, obj)
    blind = _commands(scenario_name, gripper, force_source, True, monkeypatch, obj)
    assert len(seen) == len(blind) > 100
    for (grip_a, arm_a), (grip_b, arm_b) in zip(seen, blind):
        assert grip_a == grip_b
        assert (arm_a is None) == (arm_b is None)
        if arm_a is not None:
            np.testing.assert_array_equal(arm_a, arm_b)


def test_the_scrub_removes_what_the_oracle_needs() -> None:
    """The check can fail: the oracle source, which reads the load cell, gives another estimate when scrubbed."""
    from perception.force import make_pipeline
    from perception.force.observer import PipelineConfig
    from sim_cell.grippers import make_gripper

    spec = make_gripper("origami3").spec
    obs = Observation(0.0, np.zeros(7), np.zeros(7), Pose((0, 0, 0)), np.zeros((3, 3)), np.zeros((3, 3)), 0.0, None,
                      None, None, 2.0, Pose((0.5, 0.0, 0.02)))
    est = make_pipeline("oracle", 0, spec, 1 / 60, PipelineConfig(), 4.0).update(obs, 0.0)
    blind = make_pipeline("oracle", 0, spec, 1 / 60, PipelineConfig(), 4.0).update(scrubbed(obs), 0.0)
    assert np.isfinite(est.raw_n) and est.fault is None  # it read the load cell's 2 N (through its noise)
    assert not np.isfinite(blind.raw_n) and blind.fault is not None  # nothing to read: a sensing fault


SCENARIO_DIR = scenario_path("fragile").parent
SCENARIO_FILES = sorted(str(p.relative_to(SCENARIO_DIR)) for p in SCENARIO_DIR.rglob("*.yaml")
                        if "\nscenario:" not in "\n" + p.read_text())  # every shipped scenario file; a campaign's
# grid (it names a scenario, and the sources it compares) is not one


@pytest.mark.parametrize("scenario_file", SCENARIO_FILES)
def test_no_shipped_scenario_closes_a_grip_on_the_load_cell(scenario_file: str) -> None:
    """Every shipped scenario (the default included, and the campaigns' short pick, which names no source) runs each
    gripper on its own sensors: the load cell's `oracle` is a baseline a user asks for by name, never a default."""
    from perception.force import source_for
    from sim_cell.grippers import GRIPPERS, make_gripper

    scenario = load_scenario(SCENARIO_DIR / scenario_file)
    ran = {g: source_for(scenario.force_source, make_gripper(g).spec) for g in GRIPPERS}
    assert "oracle" not in ran.values(), ran


def test_a_source_that_does_not_serve_the_gripper_falls_back_to_its_own_sensors_not_the_load_cell() -> None:
    """A source named for a gripper it does not serve (the jaws' drive on the origami) runs the gripper's own: no
    gripper's own is the load cell."""
    from perception.force import FORCE_SOURCES, source_for
    from sim_cell.grippers import GRIPPERS, make_gripper

    assert all(make_gripper(g).spec.force_source != "oracle" for g in GRIPPERS)
    fallen = {(name, g): source_for(name, make_gripper(g).spec) for name in FORCE_SOURCES if name != "oracle"
              for g in GRIPPERS}
    assert "oracle" not in fallen.values(), fallen
    assert fallen[("jaw-effort", "origami3")] == "origripnet"  # the origami's own: its wrist camera
