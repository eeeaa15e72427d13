"""The control loop: fixed rates, named timed sections, one result per run."""

from __future__ import annotations

import dataclasses
import time
from collections import defaultdict
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from app.run.judge import LET_GO_ABOVE_M, Tracker
from app.run.recorder import Recorder
from app.run.scenario import Scenario, declared
from controllers.grasp import TERMINAL, GraspState, GraspStateMachine, Task
from perception.force import Pipeline, make_pipeline, source_for
from perception.grasp.choice import Choice, NothingToGrasp, PlanOptions, plan
from sim_cell.camera_stream import CameraStream
from sim_cell.grippers import GRIPPERS, gripper_specs
from sim_cell.interface import ACTUATOR_UNITS, Approach, CameraFrame, Cell, GraspPlan, Observation, actuator_measured
from sim_cell.world import SimCell

AUTO = "auto"  # the gripper the planner chooses

SECTIONS = ("physics", "rendering", "estimation", "control", "recording")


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
    gripper: str  # the gripper that ran the grasp
    chosen_by: str  # "planner" (the scenario asked for auto) or "user"
    confidence: dict[str, float]  # each candidate gripper's P(success) for its best grasp
    candidates: dict[str, str]  # why each gripper was ruled in or out
    states: dict[str, float]  # sim seconds in each state
    peak_force_true_n: float
    force_limit_n: float
    target_force_n: float
    broken: bool
    dropped: bool
    placed_error_m: float | None  # how far the object's centre ended from where the grasp, carried to the goal,
    # puts it: the goal plus the centre's offset from the tool as the lift began (m, horizontal)
    grip_range: tuple[float, float]  # the actuator's command and reading, lowest to highest, in `grip_unit`
    grip_unit: str  # kPa (pressure, vacuum) or N (jaw force)
    sim_time_s: float
    wall_time_s: float
    recording: str | None
    ticks: int
    peak_finger_speed_rad_s: float  # fastest finger joint speed seen in any physics step (rad/s)
    sections: dict[str, float] = field(default_factory=dict)  # wall seconds per loop section
    real_time_factor: float = 0.0
    force_source: str = ""  # the force source that ran (a rigid head runs on its own sensors)
    plan_s: float = 0.0  # wall time of the planning on the overhead frame (s)
    overshoot_pct: float = 0.0  # peak true force over the target in force from contact to release (% of the target)
    time_to_hold_s: float | None = None  # from the start of the grip to a settled hold (s)
    hold_pressure_kpa: float | None = None  # the actuator held when the grip settled (kPa, or N for the jaws)
    slips: int = 0  # slip events the controller answered
    fault: str | None = None  # the first sensing fault the controller saw, and what it did is in `reason`
    injected_fault: str | None = None  # the fault the cell was told to inject
    broken_at_s: float | None = None
    pulled_at_s: float | None = None  # when the cell's configured pull on the held object began (truth, for benches)
    slipped_m: float | None = None  # how far the pull moved the object against the gripper within PULL_WINDOW_S (m)
    sank_in_grip_m: float | None = None  # the most the object sank in the grip while carried (m, truth)
    held_lifted: bool = False  # the object was still in the grip when the lift and its hold ended: the seed's
    # Grasp-and-Hold (truth, the judge's)
    scores: dict[str, float] = field(default_factory=dict)  # each ranked candidate's raw score of its plan (calibration)
    press_peak_n: float | None = None  # a pressing head (the bed): the highest press its estimate read (N)
    press_true_n: float | None = None  # ... and its push as it jammed, by the wrist sensor (the judge's: 0.1 N noise) (N)
    contact_frames: dict[str, int] = field(default_factory=dict)  # contact detection per tick against the fingers
    # touching (true force > TOUCH_FORCE_N): true/false positives and negatives
    contact_frames_data_set: dict[str, int] = field(default_factory=dict)  # ... against the data set's 0.1 N
    events: list[tuple[float, str, str]] = field(default_factory=list)  # (sim time, kind, what): slips and faults
    attempts: int = 1  # grasps tried: each one that failed before the object left the table was planned again
    regrasps: list[str] = field(default_factory=list)  # why each grasp before the last failed
    pipelined: bool = True  # the wrist frames were rendered on the other core (else all on the control core)
    camera_latency_s: float = 0.0  # how old a camera frame is when the controller gets it (s): one wrist period
    frames_by_worker: int = 0  # wrist frames the worker rendered (pipelined); the rest on the control core
    frames_dropped: int = 0  # wrist frames lost with a failed worker

    def to_json(self) -> dict:
        """As a JSON-ready dict; a limit that was not given (infinite) is null."""
        out = asdict(self)
        out["force_limit_n"] = self.force_limit_n if np.isfinite(self.force_limit_n) else None
        return out


def run_scenario(scenario: Scenario, scenario_text: str, record_path: Path | None,
                 before_plan: Callable[[SimCell], None] | None = None, record_as: Path | None = None,
                 on_plan: Callable[[Choice, CameraFrame], None] | None = None, pipelined: bool = False,
                 tap: Callable[[Observation, float], None] | None = None) -> RunResult:
    """Run one grasp as a closed loop in a fresh cell; records to record_path when given.

    pipelined: camera frames rendered on the other core too, by a mirror of the cell (`sim_cell/camera_stream.py`), as
    `gripcell run` does; False: all on this one (the same frames, the same run), for callers running many loops at once.

    before_plan: called with the cell once it is built, before the first overhead frame (tests move the object,
    `eval planner` takes the true mask to judge the plan by).
    on_plan: called with the first plan and the overhead frame it was made on (`eval planner` keeps both).
    tap: called every control tick with the observation and the grip command then in force (`gripcell collect lstm
    --grasp` keeps the wrist frames with the load cell's force as their labels)."""
    timer = SectionTimer()
    wall_start = time.perf_counter()
    given = declared(scenario)
    scenario = dataclasses.replace(scenario, grasp=dataclasses.replace(scenario.grasp, force_limit_n=given.force_limit_n))
    wanted = scenario.cell.gripper
    first = next(iter(GRIPPERS)) if wanted == AUTO else wanted
    latency_ticks = max(1, round(scenario.cell.control_hz / scenario.cell.wrist.rate_hz))  # one wrist period
    with SimCell(dataclasses.replace(scenario.cell, gripper=first)) as cell, \
            CameraStream(cell, latency_ticks, pipelined) as stream:  # its worker builds while this core plans
        if before_plan is not None:
            before_plan(cell)
        recorder = Recorder(record_path, scenario.name, scenario_text, record_as) if record_path else None
        finished = False
        try:
            frame = cell.observe(wrist=False, overhead=True).overhead
            choice = _choose(cell, scenario, wanted, given.squeeze_long_side, frame=frame)
            if on_plan is not None:
                on_plan(choice, frame)
            cell.change_gripper(choice.plan.gripper)  # the tool changer: the object stays where the camera saw it
            result = _loop(cell, stream, scenario, choice, wanted, recorder, timer, tap)
            result.wall_time_s = time.perf_counter() - wall_start
            result.real_time_factor = result.sim_time_s / max(sum(timer.seconds.values()), 1e-9)
            result.sections = {name: timer.seconds.get(name, 0.0) for name in SECTIONS}
            if recorder is not None:
                recorder.log_summary(result.to_json())
            finished = True
        finally:
            if recorder is not None:
                recorder.close(finished)
    return result


def _choose(cell: Cell, scenario: Scenario, wanted: str, squeeze_long_side: bool, avoid: tuple[GraspPlan, ...] = (),
            frame: CameraFrame | None = None) -> Choice:
    """Plan on the cell's own overhead frame (a fresh one unless given): every gripper for auto, else the one asked
    for; away from the grasps in `avoid`."""
    from perception.grasp.weights import load_weights

    specs = gripper_specs() if wanted == AUTO else {wanted: cell.gripper}
    tops = tuple(n for n, s in specs.items() if s.approach is Approach.TOP)
    models = load_weights(tops) if tops else {}
    frame = frame if frame is not None else cell.observe(wrist=False, overhead=True).overhead
    options = PlanOptions(force_limit_n=scenario.grasp.force_limit_n, squeeze_long_side=squeeze_long_side, avoid=avoid,
                          grasp_at=scenario.planner.grasp_at)
    return plan(frame, specs, models, options)


def _regrasp(cell: Cell, scenario: Scenario, fsm: GraspStateMachine, obs: Observation, recorder: Recorder | None,
             tick: int) -> None:
    """The state machine let go of a failed grasp and is home: plan again for the same head on a fresh overhead frame
    (the object may have moved), away from the grasps that failed."""
    frame = cell.observe(wrist=False, overhead=True).overhead
    try:
        choice = _choose(cell, scenario, cell.config.gripper, declared(scenario).squeeze_long_side, tuple(fsm.tried),
                         frame)
    except NothingToGrasp as err:
        fsm.fail(obs.stamp_s, f"{fsm.regrasps[-1]}; nothing else to try ({err})")
        return
    fsm.replan(choice.plan, obs)
    if recorder:
        recorder.log_plan(choice, frame, tick)


def _loop(cell: SimCell, stream: CameraStream, scenario: Scenario, choice: Choice, wanted: str,
          recorder: Recorder | None, timer: SectionTimer, tap: Callable[[Observation, float], None] | None = None
          ) -> RunResult:
    cfg, spec = scenario.cell, cell.gripper
    wrist_every = stream.latency_ticks
    overhead_every = max(1, round(cfg.control_hz / cfg.overhead.rate_hz))
    def pipeline() -> Pipeline:  # the force estimate of one grasp
        return make_pipeline(scenario.force_source, cfg.seed, spec, cell.control_dt_s, scenario.perception,
                             scenario.grasp.force_limit_n)

    source = pipeline()
    obs = cell.observe(wrist=True, overhead=True, frames=True)
    fsm = GraspStateMachine(cell, scenario.grasp, obs, choice.plan)
    if recorder:
        recorder.log_setup(cell.visual_shapes(), fsm.force_limit_n, fsm.target_force_n, spec.actuator)
        recorder.log_plan(choice, obs.overhead)
    tracker, logged, events, tick, break_logged = Tracker(), 0, 0, 0, False
    end_at, command = None, 0.0
    while obs.stamp_s < scenario.max_sim_time_s and (end_at is None or obs.stamp_s < end_at):
        if tap is not None:
            tap(obs, command)
        with timer.section("estimation"):
            estimate = source.update(obs, command)
        with timer.section("control"):
            cmd = fsm.tick(obs, estimate)
            command = cmd.grip
            if fsm.wants_plan:
                _regrasp(cell, scenario, fsm, obs, recorder, tick)
                source = pipeline()  # a fresh estimate for a fresh grasp
                tracker.new_grasp()
        tracker.track_pull(obs, cell.pulled_at_s)
        if fsm.state is GraspState.RELEASE and tracker.last_state is GraspState.PLACE:
            tracker.let_go_clearance_m = cell.object_clearance_m()  # truth: the judge's, how high the place let go
        tracker.update(obs, fsm.state, command, actuator_measured(obs, spec.actuator), estimate,
                       fsm.grip.effective_target_n)
        with timer.section("recording"):
            if recorder:
                recorder.log_tick(tick, obs, estimate, cmd, fsm.state, fsm.grip.effective_target_n)
                for t in fsm.transitions[logged:]:
                    recorder.log_transition(t, tick)
                for event in fsm.events[events:]:
                    recorder.log_event(*event, estimate.value_n)
                if cell.broken_at_s is not None and not break_logged:
                    recorder.log_break(cell.broken_at_s, obs.load_cell_force_n, cell.object.break_force_n)
                    break_logged = True
            logged, events = len(fsm.transitions), len(fsm.events)
        if fsm.state in TERMINAL and end_at is None:
            end_at = obs.stamp_s + scenario.settle_after_s
        with timer.section("physics"):
            cell.act(cmd)
            cell.step()
        tick += 1
        with timer.section("rendering"):
            wrist = tick % wrist_every == 0
            # the overhead camera plans once per grasp (its own fresh frame): its stream is for the recording only
            overhead = recorder is not None and tick % overhead_every == 0
            shot = stream.deliver(tick)  # the frames triggered a camera period ago (waits for the worker's)
            stream.trigger(tick, wrist, overhead)
            obs = cell.observe(wrist=False, overhead=False, frames=wrist, shot=shot)
    if fsm.state not in TERMINAL:
        fsm.fail(obs.stamp_s, f"run stopped at {scenario.max_sim_time_s:.0f} s of sim time in {fsm.state.value}")
        if recorder:
            recorder.log_transition(fsm.transitions[-1], tick)
    return dataclasses.replace(_result(scenario, cell, choice, wanted, fsm, tracker, obs, tick, recorder),
                               pipelined=stream.pipelined, camera_latency_s=wrist_every * cell.control_dt_s,
                               frames_by_worker=stream.rendered_there, frames_dropped=stream.dropped)


def _result(scenario: Scenario, cell: SimCell, choice: Choice, wanted: str, fsm: GraspStateMachine, tracker: Tracker,
            obs: Observation, ticks: int, recorder: Recorder | None) -> RunResult:
    states: dict[str, float] = defaultdict(float)
    for a, b in zip(fsm.transitions, fsm.transitions[1:] + [None]):
        end = b.stamp_s if b is not None else obs.stamp_s
        states[a.target.value] += end - a.stamp_s
    goal = np.array(scenario.grasp.place_xy_m)
    end_pose = obs.object_pose  # truth: the judge's
    point = np.array(end_pose.position)
    if tracker.carried_offset_m is not None:  # the tool goes to the goal: the object's centre, as gripped, beside it.
        goal = goal + tracker.carried_offset_m  # (Judged on the centre, not on a point of the tool's carried along
        # with the object: the tool's frame sits 7 cm above what the jaws hold, so an object that settled onto a face
        # once let go moved that point by up to 6 cm, its centre by 1.5.)
    placed_error = float(np.linalg.norm(point[:2] - goal))
    resting = cell.object_resting()  # truth: the judge's
    reasons = _failures(scenario, cell, fsm, tracker, placed_error, resting)
    unit, scale = ACTUATOR_UNITS[cell.gripper.actuator]
    return RunResult(
        scenario=scenario.name,
        outcome="failure" if reasons else "success",
        reason="; ".join(reasons) if reasons else ("placed within tolerance" if scenario.grasp.task is Task.PICK_PLACE
                                                    else "held lifted") + ", force within the limit"
        + (f"; sensing fault ({fsm.fault}): carried on the last safe pressure" if fsm.fault else ""),
        gripper=cell.config.gripper,
        chosen_by="planner" if wanted == AUTO else "user",
        confidence={n: c.confidence for n, c in choice.candidates.items()},
        candidates={n: c.why for n, c in choice.candidates.items()},
        states=dict(states),
        peak_force_true_n=tracker.peak_force_n,
        force_limit_n=fsm.force_limit_n,
        target_force_n=fsm.target_force_n,
        broken=cell.broken,
        dropped=tracker.dropped,
        placed_error_m=placed_error,
        grip_range=(float(tracker.p_min) * scale, float(tracker.p_max) * scale),
        grip_unit=unit,
        sim_time_s=obs.stamp_s,
        wall_time_s=0.0,
        recording=str(recorder.path) if recorder else None,
        ticks=ticks,
        peak_finger_speed_rad_s=cell.peak_finger_speed,
        force_source=source_for(scenario.force_source, cell.gripper),
        plan_s=choice.plan_s,
        overshoot_pct=100.0 * max(tracker.overshoot, 0.0),
        time_to_hold_s=_time_to_hold(fsm),
        hold_pressure_kpa=fsm.hold_pressure_pa * scale if fsm.hold_pressure_pa is not None else None,
        slips=fsm.grip.slips,
        fault=fsm.fault,
        injected_fault=scenario.cell.fault.name if scenario.cell.fault is not None else None,
        broken_at_s=cell.broken_at_s,
        pulled_at_s=cell.pulled_at_s,
        slipped_m=tracker.slipped_m,
        sank_in_grip_m=tracker.sank_in_grip_m,
        held_lifted=bool(tracker.held_lifted),
        scores={n: c.score for n, c in choice.candidates.items() if c.score is not None},
        press_peak_n=fsm.grip.press_peak_n,
        press_true_n=tracker.closed_at_n if fsm.grip.press_peak_n is not None else None,
        contact_frames=dict(tracker.contact),
        contact_frames_data_set=dict(tracker.contact_data_set),
        events=list(fsm.events),
        attempts=fsm.attempts,
        regrasps=fsm.regrasps,
    )


def _failures(scenario: Scenario, cell: SimCell, fsm: GraspStateMachine, tracker: Tracker, placed_error: float,
              resting: bool) -> list[str]:
    """Why the run failed, judged on the truth (empty: it succeeded)."""
    reasons = []
    if fsm.state is GraspState.FAILED:
        reasons.append(fsm.failure_reason)
    if tracker.peak_force_n > fsm.force_limit_n:
        reasons.append(f"true grip force {tracker.peak_force_n:.2f} N exceeded the {fsm.force_limit_n:.2f} N limit")
    if cell.broken:
        reasons.append("object broke")
    if tracker.dropped:
        reasons.append("object dropped while carried")
    placing = scenario.grasp.task is Task.PICK_PLACE
    let_go = tracker.let_go_clearance_m
    if fsm.state is GraspState.DONE and placing and let_go is not None and let_go > LET_GO_ABOVE_M:
        reasons.append(f"object let go {let_go * 100:.1f} cm over the table")
    if fsm.state is GraspState.DONE and placing and not (placed_error <= scenario.place_tolerance_m and resting):
        reasons.append(f"object ended {placed_error * 100:.1f} cm from the goal"
                       f"{'' if resting else ', not resting on the table'}")
    return reasons


def _time_to_hold(fsm: GraspStateMachine) -> float | None:
    """From entering GRIP to the settled hold (the move to LIFT), when both happened (s)."""
    grip = next((t.stamp_s for t in fsm.transitions if t.target is GraspState.GRIP), None)
    held = next((t.stamp_s for t in fsm.transitions if t.source is GraspState.HOLD and t.target is GraspState.LIFT), None)
    return held - grip if grip is not None and held is not None else None
