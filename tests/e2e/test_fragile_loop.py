"""Force-limited gripping on OriGripNet's estimate, and the controller under each injected fault."""

from __future__ import annotations

import dataclasses

import pytest

from app.run.loop import RunResult, run_scenario
from app.run.scenario import load_scenario, scenario_path
from sim_cell.faults import FAULTS, FaultConfig


def _fragile(obj: str, source: str = "origripnet", fault: str | None = None, seed: int = 0,
             fault_at_s: float = 3.2, real_world: bool = False) -> RunResult:
    base = load_scenario(scenario_path("fragile"))
    cell = dataclasses.replace(base.cell, object=obj, seed=seed,
                               fault=FaultConfig(fault, start_s=fault_at_s) if fault else None)
    cell = cell.in_the_real_world() if real_world else cell
    return run_scenario(dataclasses.replace(base, force_source=source, cell=cell), "", None)


def test_origripnet_carries_a_fragile_object_without_breaking_it() -> None:
    r = _fragile("tofu")
    assert r.outcome == "success", r.reason
    assert not r.broken and r.peak_force_true_n < r.force_limit_n
    assert r.contact_frames["fp"] <= 0.05 * (r.contact_frames["fp"] + r.contact_frames["tn"])


def test_a_light_cup_held_in_the_fingers_does_not_turn_in_the_carry() -> None:
    """The fingers' soft contact patches resist a twist about the squeeze axis (`pad_spin_friction_m`). With point
    contacts alone the two fingers were a hinge: the paper cup, held at 0.6 N in the real world's cell, swung about
    the axis to 47 degrees in the carry (six slips seen, the target raised), was set down tilted, fell on its side
    and ended 3.2 cm from its goal. Now no slip is seen and it lands where it was to go."""
    r = _fragile("paper-cup", real_world=True)
    assert r.outcome == "success", r.reason
    assert r.slips == 0 and r.placed_error_m < 0.01, (r.slips, r.placed_error_m)


def test_open_loop_has_no_feedback_to_stop_it_from_crushing_a_delicate_object() -> None:
    r = _fragile("cream-puff", source="open-loop")
    assert r.broken and r.outcome == "failure" and "broke" in r.reason


@pytest.mark.parametrize("fault", FAULTS)
def test_each_fault_leaves_the_object_whole_and_the_run_says_what_happened(fault: str) -> None:
    r = _fragile("tomato", fault=fault, fault_at_s=2.3)  # while the pressure ramps: a frozen image shows then
    assert not r.broken, r.reason
    assert r.peak_force_true_n <= r.force_limit_n
    assert r.injected_fault == fault
    assert r.fault is not None, f"{fault} went unnoticed: {r.reason}"
    assert "aborted safely" in r.reason and r.fault in r.reason  # while gripping: vent, the object stays down
    assert any(kind == "fault" for _, kind, _ in r.events)


@pytest.mark.slow  # CI's slow step runs it (the default run stays under 6 minutes)
@pytest.mark.parametrize("fault", FAULTS)
def test_a_fault_while_carrying_holds_the_last_safe_pressure_and_places_the_object(fault: str) -> None:
    r = _fragile("tomato", fault=fault, fault_at_s=6.5)  # in transport
    assert not r.broken and not r.dropped, r.reason
    assert r.outcome == "success" and f"sensing fault ({r.fault}): carried on the last safe pressure" in r.reason
    assert r.events[0][1] == "fault" and "transport" in r.events[0][2]


def test_the_force_view_holds_raw_filtered_band_true_limit_and_contact(tmp_path) -> None:  # noqa: ANN001
    from app.run.inspect_rrd import read_recording

    base = load_scenario(scenario_path("fragile"))
    path = tmp_path / "fragile.rrd"
    scenario = dataclasses.replace(base, cell=dataclasses.replace(base.cell, object="strawberry"))
    r = run_scenario(scenario, scenario_path("fragile").read_text(), path)
    data = read_recording(path)
    for stream in ("force/raw", "force/physics", "force/estimate", "force/estimate_band", "force/true", "force/limit",
                   "force/target", "force/contact", "state"):
        assert stream in data, stream
    raw, filtered = data["force/raw"], data["force/estimate"]
    assert 0 < len(raw) < len(filtered)  # the raw estimate at camera rate, the filtered one every tick
    assert 0 < len(data["force/physics"]) <= len(raw)  # the joints' deflection's, on the frames it could be made
    assert r.outcome == "success" and not r.broken and r.recording == str(path), r.reason


def test_the_filter_follows_a_touch_so_a_strawberry_is_not_squeezed_half_again_past_its_target() -> None:
    """The real world (the camera's noise, the grained table, a drawn break force): while the filter weighed each
    frame by its whole error, mostly a bias that lasts the grasp, it lagged the touch and the pressure ramped on, to
    79 % over the 0.4 N target at this seed (0.71 N of the 0.8 N limit); weighed by its frame-to-frame part, 28 %."""
    base = load_scenario(scenario_path("fragile"))
    cell = dataclasses.replace(base.cell, object="strawberry", seed=1).in_the_real_world()
    r = run_scenario(dataclasses.replace(base, force_source="origripnet", cell=cell), "", None)
    assert r.outcome == "success" and not r.broken, r.reason
    assert r.overshoot_pct < 40.0


@pytest.mark.parametrize(("gripper", "clear_min", "covered_max"), [
    ("origami3", 0.75, 0.25), pytest.param("origami2", 0.5, 0.67, marks=pytest.mark.slow)])
def test_the_wrist_view_is_judged_by_the_markers_the_joint_network_finds(gripper: str, clear_min: float,
                                                                          covered_max: float,
                                                                          monkeypatch: pytest.MonkeyPatch) -> None:
    """In a clear view at least half the markers show their colour where the joint network puts them, in every frame
    (origami3: 6 of 8, the two base markers do not show; origami2: 4 of 6); with the middle 60 % of the image covered
    fewer show, and the run aborts naming the markers. (The shipped origami3 joint network spreads its heat maps as
    wide in a clear view as covered: judged by the spread, this tomato broke at 2.73 N of its 2 N limit.)"""
    from perception.force.observer import ForcePipeline

    seen: list[tuple[float, float]] = []
    real = ForcePipeline._markers_seen

    def probe(self: ForcePipeline, raw, obs):  # noqa: ANN001, ANN202
        marks = real(self, raw, obs)
        if marks is not None:
            seen.append((obs.stamp_s, float(marks.mean())))
        return marks

    monkeypatch.setattr(ForcePipeline, "_markers_seen", probe)
    base = load_scenario(scenario_path("fragile"))
    cell = dataclasses.replace(base.cell, object="tomato", gripper=gripper, fault=FaultConfig("occlusion", start_s=2.3))
    r = run_scenario(dataclasses.replace(base, force_source="origripnet", cell=cell), "", None)
    clear = [f for t, f in seen if t < 2.3]
    covered = [f for t, f in seen if t >= 2.3]
    assert len(clear) > 30 and min(clear) >= clear_min
    assert covered and max(covered[:3]) <= covered_max
    assert not r.broken and "aborted safely" in r.reason and "of its markers seen where" in r.fault, r.reason
