"""Benchmarks that print the figures the README quotes."""

from __future__ import annotations

from pathlib import Path

from app.machine import machine
from app.run.loop import SECTIONS, RunResult, run_scenario
from app.run.scenario import Scenario

LOOP_SCENARIOS = ("pick-and-place", "fragile", "pick-top")  # the origami default, a fragile grip on the estimate,
# a top-down pick
TWO_CORES = 2
TIMING = {"wall_time_s", "sections", "real_time_factor", "plan_s", "pipelined", "frames_by_worker", "recording"}


def bench_loop(scenarios: list[tuple[Scenario, str]], record_dir: Path, sequential_only: bool = False) -> dict:
    """Each scenario with both cameras and recording on, pipelined and then sequential: real-time factor, section
    shares, the loop's wall time over its physics alone, and whether both ways ran the same grasp."""
    runs = []
    for scenario, text in scenarios:
        pair = {}
        for pipelined in (False,) if sequential_only else (True, False):
            path = record_dir / f"{scenario.name}-{'pipelined' if pipelined else 'sequential'}.rrd"
            pair[pipelined] = run_scenario(scenario, text, path, pipelined=pipelined)
            runs.append(_figures(scenario.name, pair[pipelined]))
        if len(pair) == 2:
            same = _outcome(pair[True]) == _outcome(pair[False])
            runs[-2]["same_as_sequential"] = runs[-1]["same_as_sequential"] = same
        # The least loop/physics any loop on two cores could reach: the sequential run's work (every section on one
        # core) shared evenly by both, nothing waiting
        runs[-1]["two_core_floor"] = runs[-1]["loop_to_physics"] / TWO_CORES
    return {"runs": runs, "machine": machine()}


def _figures(name: str, result: RunResult) -> dict:
    loop_wall = sum(result.sections.values())
    return {
        "scenario": name,
        "loop": "pipelined" if result.pipelined else "sequential",
        "real_time_factor": result.real_time_factor,
        # the loop's wall time over its physics alone: how much the cameras, estimate, control and recording add,
        # a figure that moves far less than the real-time factor with the machine's speed
        "loop_to_physics": loop_wall / max(result.sections["physics"], 1e-9),
        "sim_time_s": result.sim_time_s,
        "loop_wall_s": loop_wall,
        "wall_time_s": result.wall_time_s,
        "sections": {k: result.sections[k] / loop_wall for k in SECTIONS},
        "section_seconds": result.sections,
        "frames_by_worker": result.frames_by_worker,
        "camera_latency_s": result.camera_latency_s,
        "force_source": result.force_source,
        "gripper": result.gripper,
        "outcome": result.outcome,
    }


def _outcome(result: RunResult) -> dict:
    """Everything a run reports but its timing."""
    return {k: v for k, v in result.to_json().items() if k not in TIMING}
