"""The grasp state machine: guarded transitions, timeouts with reasons."""

from __future__ import annotations

import dataclasses

import pytest

from app.run.loop import RunResult, run_scenario
from app.run.scenario import DEFAULT_SCENARIO, load_scenario
from controllers.grasp import StateTimeouts


def test_default_run_walks_every_state_in_order(default_run: tuple[RunResult, object]) -> None:
    result, _ = default_run
    assert list(result.states) == [
        "approach", "descend", "grip", "hold", "lift", "transport", "place", "release", "retreat", "done"
    ]
    assert result.outcome == "success", result.reason


def test_a_state_timeout_fails_with_its_reason() -> None:
    scenario = load_scenario(DEFAULT_SCENARIO)
    grasp = dataclasses.replace(scenario.grasp, timeouts=StateTimeouts(grip=0.2))
    result = run_scenario(dataclasses.replace(scenario, grasp=grasp), "", None)
    assert result.outcome == "failure"
    assert "timeout in grip after 0.2 s" in result.reason
    assert "failed" in result.states and "lift" not in result.states


def test_an_object_too_wide_fails_before_moving_down() -> None:
    scenario = load_scenario(DEFAULT_SCENARIO)
    cell = dataclasses.replace(scenario.cell, object="random_urdfs/000/000.urdf")
    result = run_scenario(dataclasses.replace(scenario, cell=cell), "", None)
    assert result.outcome == "failure"
    assert "does not fit" in result.reason
    assert "descend" not in result.states


def test_a_target_raised_in_the_transport_is_no_touchdown_as_the_place_begins(monkeypatch: pytest.MonkeyPatch) -> None:
    """The paper cup (clean cell, OriGripNet, seed 0) held by point contacts (no torsional friction at the finger
    pads: a hinge about the squeeze axis) slips in the transport and its target is raised: the grip is still rising
    to it as the place begins, which once read as a touchdown and let the cup go 0.3 s into the place, 3 cm short of
    its goal. The place now runs on to its set-down."""
    from app.fragile.bench import _scenario
    from sim_cell.grippers.base import Gripper

    monkeypatch.setattr(Gripper, "pad_spin_friction_m", 0.0)  # the hinge: the slip this guard is for
    result = run_scenario(_scenario("paper-cup", "origripnet", 0, "clean"), "", None, pipelined=False)
    assert any(e[1] == "slip" and "transport: target raised" in e[2] for e in result.events), result.events
    assert result.states["place"] > 1.0, result.states
