"""The control loop: fixed rates, named timed sections, one result per run."""

from __future__ import annotations

import time
from collections import defaultdict
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from app.recorder import Recorder
from app.scenario import Scenario
from controllers.grasp import TERMINAL, GraspState, GraspStateMachine
from perception.force import make_force_source
from perception.force.dataset import CONTACT_FORCE_N
from perception.force.observer import ForcePipeline
from perception.force.sources import ForceEstimate
from sim_cell.interface import Observation
from sim_cell.world import SimCell

SECTIONS = ("physics", "rendering", "estimation", "control", "recording")
TOUCH_FORCE_N = 0.01  # the fingers touch the object when the true force exceeds this (N): contact detection's truth.
# The force data set's 0.1 N (seed 000's objects, gripped at newtons) would call a 0.13 N grip on a wafer 'no contact'.


class SectionTimer:
    """Wall time spent in each named section of the loop."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = defaultdict(float)

    @contextmanager
    def section(self, name: str) -> Iterator[None]:
        start = time.perf_counter()
        try:
            yield
        finally:
            self.seconds[name] += time.perf_counter() - start


@dataclass
class RunResult:
    """What a run reports: outcome, reason, time in each state, forces, timing."""

    scenario: str
    outcome: str  # "success" or "failure"
    reason: str
    states: dict[str, float]  # sim seconds in each state
    peak_force_true_n: float
    force_limit_n: float
    target_force_n: float
    broken: bool
    dropped: bool
    placed_error_m: float | None  # object centre distance from the place goal at the end (m)
    pressure_range_kpa: tuple[float, float]
    sim_time_s: float
    wall_time_s: float
    recording: str | None
    ticks: int
    peak_finger_speed_rad_s: float  # fastest finger joint speed seen in any physics step (rad/s)
    sections: dict[str, float] = field(default_factory=dict)  # wall seconds per loop section
    real_time_factor: float = 0.0
    force_source: str = ""
    overshoot_pct: float = 0.0  # peak true force over the target in force from contact to release (% of the target)
    time_to_hold_s: float | None = None  # from the start of the grip to a settled hold (s)
    hold_pressure_kpa: float | None = None  # the pressure held when the grip settled (kPa)
    slips: int = 0  # slip events the controller answered
    fault: str | None = None  # the first sensing fault the controller saw, and what it did is in `reason`
    injected_fault: str | None = None  # the fault the cell was told to inject
    broken_at_s: float | None = None
    contact_frames: dict[str, int] = field(default_factory=dict)  # contact detection per tick against the fingers
    # touching (true force > TOUCH_FORCE_N): true/false positives and negatives
    contact_frames_data_set: dict[str, int] = field(default_factory=dict)  # ... against the data set's 0.1 N
    events: list[tuple[float, str, str]] = field(default_factory=list)  # (sim time, kind, what): slips and faults

    def to_json(self) -> dict:
        return asdict(self)


@dataclass
class _Tracker:
    """Ground-truth bookkeeping for the outcome: peak force, drops, pressure range."""

    peak_force_n: float = 0.0
    overshoot: float = 0.0  # largest (true force / target - 1) from contact to release
    contact: dict[str, int] = field(default_factory=lambda: {"tp": 0, "fp": 0, "tn": 0, "fn": 0})
    contact_data_set: dict[str, int] = field(default_factory=lambda: {"tp": 0, "fp": 0, "tn": 0, "fn": 0})
    p_min: float = np.inf
    p_max: float = -np.inf
    carry_offset_m: float | None = None
    dropped: bool = False

    def update(self, obs: Observation, state: GraspState, command_pa: float, est: ForceEstimate, target_n: float) -> None:
        self.peak_force_n = max(self.peak_force_n, obs.load_cell_force_n)
        if state in (GraspState.HOLD, GraspState.LIFT, GraspState.TRANSPORT, GraspState.PLACE) and target_n > 0:
            self.overshoot = max(self.overshoot, obs.load_cell_force_n / target_n - 1.0)
        for counts, threshold in ((self.contact, TOUCH_FORCE_N), (self.contact_data_set, CONTACT_FORCE_N)):
            truth = obs.load_cell_force_n > threshold
            counts[("t" if truth == est.contact else "f") + ("p" if est.contact else "n")] += 1
        self.p_min = min(self.p_min, obs.pressure_measured_pa, command_pa)
        self.p_max = max(self.p_max, obs.pressure_measured_pa, command_pa)
        gap = obs.tcp_pose.position[2] - obs.object_pose.position[2]
        if state is GraspState.LIFT and self.carry_offset_m is None:
            self.carry_offset_m = gap
        if state in (GraspState.LIFT, GraspState.TRANSPORT) and self.carry_offset_m is not None:
            self.dropped |= abs(gap - self.carry_offset_m) > 0.03


def run_scenario(scenario: Scenario, scenario_text: str, record_path: Path | None) -> RunResult:
    """Run one grasp as a closed loop in a fresh cell; records to record_path when given."""
    timer = SectionTimer()
    wall_start = time.perf_counter()
    with SimCell(scenario.cell) as cell:
        recorder = Recorder(record_path, scenario.name, scenario_text) if record_path else None
        try:
            result = _loop(cell, scenario, recorder, timer)
            result.wall_time_s = time.perf_counter() - wall_start
            result.real_time_factor = result.sim_time_s / max(sum(timer.seconds.values()), 1e-9)
            result.sections = {name: timer.seconds.get(name, 0.0) for name in SECTIONS}
            if recorder is not None:
                recorder.log_summary(result.to_json())
        finally:
            if recorder is not None:
                recorder.close()
    return result


def _loop(cell: SimCell, scenario: Scenario, recorder: Recorder | None, timer: SectionTimer) -> RunResult:
    cfg = scenario.cell
    wrist_every = max(1, round(cfg.control_hz / cfg.wrist.rate_hz))
    overhead_every = max(1, round(cfg.control_hz / cfg.overhead.rate_hz))
    source = ForcePipeline(make_force_source(scenario.force_source, cfg.seed, cfg.gripper, cell.object),
                           cell.gripper, cell.control_dt_s, scenario.perception)
    obs = cell.observe(wrist=True, overhead=True, frames=True)
    fsm = GraspStateMachine(cell, scenario.grasp, obs)
    if recorder:
        recorder.log_setup(cell.visual_shapes(), fsm.force_limit_n, fsm.target_force_n)
    tracker, logged, events, tick, break_logged = _Tracker(), 0, 0, 0, False
    end_at = None
    while obs.stamp_s < scenario.max_sim_time_s and (end_at is None or obs.stamp_s < end_at):
        with timer.section("estimation"):
            estimate = source.update(obs)
        with timer.section("control"):
            command = fsm.tick(obs, estimate)
            source.command_pa = command.pressure_pa
        tracker.update(obs, fsm.state, command.pressure_pa, estimate, fsm.pressure.effective_target_n)
        with timer.section("recording"):
            if recorder:
                recorder.log_tick(tick, obs, estimate, command, fsm.state, fsm.pressure.effective_target_n)
                for t in fsm.transitions[logged:]:
                    recorder.log_transition(t)
                for event in fsm.events[events:]:
                    recorder.log_event(*event, estimate.value_n)
                if cell.broken_at_s is not None and not break_logged:
                    recorder.log_break(cell.broken_at_s, obs.load_cell_force_n, cell.object.break_force_n)
                    break_logged = True
            logged, events = len(fsm.transitions), len(fsm.events)
        if fsm.state in TERMINAL and end_at is None:
            end_at = obs.stamp_s + scenario.settle_after_s
        with timer.section("physics"):
            cell.act(command)
            cell.step()
        tick += 1
        with timer.section("rendering"):
            wrist = tick % wrist_every == 0
            obs = cell.observe(wrist=wrist, overhead=tick % overhead_every == 0, frames=wrist)
    if fsm.state not in TERMINAL:
        fsm.fail(obs.stamp_s, f"run stopped at {scenario.max_sim_time_s:.0f} s of sim time in {fsm.state.value}")
        if recorder:
            recorder.log_transition(fsm.transitions[-1])
    return _result(scenario, cell, fsm, tracker, obs, tick, recorder)


def _result(scenario: Scenario, cell: SimCell, fsm: GraspStateMachine, tracker: _Tracker, obs: Observation,
            ticks: int, recorder: Recorder | None) -> RunResult:
    states: dict[str, float] = defaultdict(float)
    for a, b in zip(fsm.transitions, fsm.transitions[1:] + [None]):
        end = b.stamp_s if b is not None else obs.stamp_s
        states[a.target.value] += end - a.stamp_s
    goal = np.array(scenario.grasp.place_xy_m)
    placed_error = float(np.linalg.norm(np.array(obs.object_pose.position[:2]) - goal))
    resting = abs(obs.object_pose.position[2] - cell.object.start_pose.position[2]) < 0.01
    reasons = []
    if fsm.state is GraspState.FAILED:
        reasons.append(fsm.failure_reason)
    if tracker.peak_force_n > fsm.force_limit_n:
        reasons.append(f"true grip force {tracker.peak_force_n:.2f} N exceeded the {fsm.force_limit_n:.2f} N limit")
    if cell.broken:
        reasons.append("object broke")
    if tracker.dropped:
        reasons.append("object dropped while carried")
    if fsm.state is GraspState.DONE and not (placed_error <= scenario.place_tolerance_m and resting):
        reasons.append(f"object ended {placed_error * 100:.1f} cm from the goal"
                       f"{'' if resting else ', not resting on the table'}")
    return RunResult(
        scenario=scenario.name,
        outcome="failure" if reasons else "success",
        reason="; ".join(reasons) if reasons else "placed within tolerance, force within the limit"
        + (f"; sensing fault ({fsm.fault}): carried on the last safe pressure" if fsm.fault else ""),
        states=dict(states),
        peak_force_true_n=tracker.peak_force_n,
        force_limit_n=fsm.force_limit_n,
        target_force_n=fsm.target_force_n,
        broken=cell.broken,
        dropped=tracker.dropped,
        placed_error_m=placed_error,
        pressure_range_kpa=(float(tracker.p_min) / 1000.0, float(tracker.p_max) / 1000.0),
        sim_time_s=obs.stamp_s,
        wall_time_s=0.0,
        recording=str(recorder.path) if recorder else None,
        ticks=ticks,
        peak_finger_speed_rad_s=cell.peak_finger_speed,
        force_source=scenario.force_source,
        overshoot_pct=100.0 * max(tracker.overshoot, 0.0),
        time_to_hold_s=_time_to_hold(fsm),
        hold_pressure_kpa=fsm.hold_pressure_pa / 1000.0 if fsm.hold_pressure_pa is not None else None,
        slips=fsm.pressure.slips,
        fault=fsm.fault,
        injected_fault=scenario.cell.fault.name if scenario.cell.fault is not None else None,
        broken_at_s=cell.broken_at_s,
        contact_frames=dict(tracker.contact),
        contact_frames_data_set=dict(tracker.contact_data_set),
        events=list(fsm.events),
    )


def _time_to_hold(fsm: GraspStateMachine) -> float | None:
    """From entering GRIP to the settled hold (the move to LIFT), when both happened (s)."""
    grip = next((t.stamp_s for t in fsm.transitions if t.target is GraspState.GRIP), None)
    held = next((t.stamp_s for t in fsm.transitions if t.source is GraspState.HOLD and t.target is GraspState.LIFT), None)
    return held - grip if grip is not None and held is not None else None
