"""The grasp state machine: guarded transitions, timeouts with reasons."""

from __future__ import annotations

import dataclasses

import numpy as np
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


def test_the_margins_ceiling_only_comes_down_within_a_grasp(monkeypatch: pytest.MonkeyPatch) -> None:
    """The wafer in the real world (OriGripNet, seed 0, a 0.5 N limit): a light grip's estimate dips in and out of
    contact, and out of it the open fingers' small uncertainty applied, which lifted the margin's ceiling on the
    target again (0.23 to 0.45 N in HOLD). Within a grasp the ceiling now only comes down."""
    from app.fragile.bench import _scenario
    from controllers.grasp import GraspState, GraspStateMachine

    seen: list[tuple[GraspState, float, object]] = []
    tick = GraspStateMachine.tick

    def watched(self: GraspStateMachine, obs, estimate):  # noqa: ANN001, ANN202 - the state machine's own tick
        command = tick(self, obs, estimate)
        seen.append((self.state, self.grip.ceiling_n, self.grip))
        return command

    monkeypatch.setattr(GraspStateMachine, "tick", watched)
    run_scenario(_scenario("wafer", "origripnet", 0, "real"), "", None, pipelined=False)
    held = [(ceiling, grip) for state, ceiling, grip in seen if state is GraspState.HOLD]
    assert any(np.isfinite(ceiling) for ceiling, _ in held), "the margin never capped the target: no case to test"
    rises = [(a, b) for (a, grip_a), (b, grip_b) in zip(held, held[1:]) if grip_a is grip_b and b > a]
    assert not rises, rises[:5]


@pytest.mark.parametrize("view", ["the camera's", None, False])
def test_a_loss_of_contact_in_the_carry_is_no_loss_while_the_wrist_image_still_shows_the_object(
        monkeypatch: pytest.MonkeyPatch, view: object) -> None:
    """The wafer (clean cell, OriGripNet, seed 0) carried and placed with its estimate read as nothing from the transport
    on, as a light grip's estimate dips (the meringue's in the real world, 0.1 to 0.19 N true): the wrist image, still
    showing the wafer between the fingers, keeps that from being called a loss, and the set-down runs to its end before
    the fingers let go, a tick's contact in it notwithstanding (a light grip's "contact ended" in the set-down once
    let the meringue fall 2.1 to 4.4 cm). An image that cannot tell (None) or no longer shows it (False) leaves the
    loss to the estimate: lost, as before."""
    from app.fragile.bench import _scenario
    from controllers.grasp import GraspState, GraspStateMachine

    tick, machines, blips = GraspStateMachine.tick, [], []

    def blind(self: GraspStateMachine, obs, estimate):  # noqa: ANN001, ANN202 - the state machine's own tick
        machines.append(self)
        if self.state in (GraspState.TRANSPORT, GraspState.PLACE):
            seen = estimate.in_view if view == "the camera's" else view
            blip = self._setting_down and not blips  # one tick of contact as the set-down begins: no grip to end
            if blip:
                blips.append(blip)
            estimate = dataclasses.replace(estimate, value_n=0.0, contact=blip, in_view=seen)
        return tick(self, obs, estimate)

    monkeypatch.setattr(GraspStateMachine, "tick", blind)
    result = run_scenario(_scenario("wafer", "origripnet", 0, "clean"), "", None, pipelined=False)
    if view == "the camera's":
        assert result.outcome == "success", result.reason
        release = next(t for t in machines[-1].transitions if t.target is GraspState.RELEASE)
        assert release.reason == "place done", release.reason
    else:
        assert result.outcome == "failure" and "object lost during transport" in result.reason, result.reason


def test_an_object_pulled_out_of_the_fingers_is_lost_though_its_fall_read_as_slips() -> None:
    """`gripcell bench slip`'s origami pull at seed 4: the object is torn out as it is lifted, the estimate still reads
    it held for 0.1 s and its fall reads as slips, whose new references are of the empty fingers. Matched against the
    contact's first reference the image shows it gone, and the loss is seen."""
    from app.run.scenario import load_scenario, scenario_path
    from app.run.slip_bench import CASES, PULL_S
    from sim_cell.disturbance import PullConfig

    gripper, scenario, pull = CASES[0]
    base = load_scenario(scenario_path(scenario))
    cell = dataclasses.replace(base.cell, gripper=gripper, seed=4, pull=PullConfig(force_n=pull, duration_s=PULL_S))
    result = run_scenario(dataclasses.replace(base, cell=cell), "", None, pipelined=False)
    assert result.dropped and result.reason.startswith("object lost during"), result.reason


def test_an_object_let_go_above_the_table_is_not_placed(monkeypatch: pytest.MonkeyPatch) -> None:
    """The wafer (clean cell, OriGripNet, seed 0) let go as its set-down begins, 4 cm over the table (its contact and
    its view lost there, as a light grip's estimate once let the meringue go by "contact ended at the place height"):
    it lands on its goal, and the judge once called that placed. A fragile object dropped so is no place; one set down
    (the same run untouched) is."""
    from app.fragile.bench import _scenario
    from controllers.grasp import GraspState, GraspStateMachine

    placed = run_scenario(_scenario("wafer", "origripnet", 0, "clean"), "", None, pipelined=False)
    assert placed.outcome == "success", placed.reason
    tick = GraspStateMachine.tick

    def early(self: GraspStateMachine, obs, estimate):  # noqa: ANN001, ANN202 - the state machine's own tick
        if self.state is GraspState.PLACE and self._setting_down:  # the set-down's first tick: let go
            estimate = dataclasses.replace(estimate, value_n=0.0, contact=False, in_view=False)
        return tick(self, obs, estimate)

    monkeypatch.setattr(GraspStateMachine, "tick", early)
    dropped = run_scenario(_scenario("wafer", "origripnet", 0, "clean"), "", None, pipelined=False)
    assert dropped.outcome == "failure" and "let go" in dropped.reason and "over the table" in dropped.reason, \
        dropped.reason


@pytest.mark.parametrize(("slips", "sunk_m", "below_m", "end_m"), [
    (0, None, 0.0, 0.0),  # no slip: the place height
    (1, 0.001, 0.0, 0.0015),  # a small sink measured: that far up, with the gain
    (1, -0.0003, 0.0, 0.0),  # a hair up the image: no sink
    (1, None, 0.0, 0.02),  # the image cannot tell: raised
    (1, 0.006, 0.0, 0.02),  # a sink too large to trust the reading of: raised
    (1, -0.006, 0.0, 0.02),  # far up the image: no sink, a turn or a bad match: raised
    (1, None, 0.03, -0.01),  # the jaws, whose wrist sensor feels the table: on below the place height
])
def test_after_a_slip_the_set_down_ends_by_the_sink_the_image_measured(slips: int, sunk_m: float | None, below_m: float,
                                                                       end_m: float) -> None:
    from types import MethodType, SimpleNamespace

    from controllers.grasp import GraspConfig, GraspStateMachine

    machine = SimpleNamespace(config=GraspConfig(), grip=SimpleNamespace(slips=slips, set_down_below_m=below_m),
                              _sunk_m=sunk_m)
    machine._sink_known = MethodType(GraspStateMachine._sink_known, machine)
    assert GraspStateMachine._set_down_end_m(machine) == pytest.approx(end_m)  # type: ignore[arg-type]


@pytest.mark.slow  # two runs in the real world, about 50 s here
@pytest.mark.parametrize("measured", [True, False])
def test_after_a_slip_the_set_down_ends_as_far_up_as_the_wrist_image_measured_the_object_sank(
        monkeypatch: pytest.MonkeyPatch, measured: bool) -> None:
    """The tofu in the real world (OriGripNet, seed 1): the object turns in the fingers as it is lifted, the image sees a
    slip, and the raised set-down, for a sink it could not measure, let it go 2.4 cm over the table. The image's sink
    (under a millimetre) ends the set-down at the place height, and the tofu is placed; with the sink unknown the
    set-down is raised as before, and the tofu dropped."""
    from app.fragile.bench import _scenario
    from controllers.grasp import GraspStateMachine

    tick = GraspStateMachine.tick

    def measured(self: GraspStateMachine, obs, estimate):  # noqa: ANN001, ANN202 - the state machine's own tick
        return tick(self, obs, estimate if measured else dataclasses.replace(estimate, sunk_m=None))

    monkeypatch.setattr(GraspStateMachine, "tick", measured)
    result = run_scenario(_scenario("tofu", "origripnet", 1, "real"), "", None, pipelined=False)
    assert result.slips >= 1, "no slip: no case to test"
    why = [text for _, kind, text in result.events if kind == "set-down"]  # what the recording's state log says
    if measured:
        assert result.outcome == "success", result.reason
        assert len(why) == 1 and "the wrist image measured the object" in why[0], why
    else:
        assert result.outcome == "failure" and "let go" in result.reason, result.reason
        assert len(why) == 1 and "2.0 cm over the place height" in why[0] and "not known" in why[0], why
