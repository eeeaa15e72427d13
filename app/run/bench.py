"""Benchmarks that print the figures the README quotes."""

from __future__ import annotations

from pathlib import Path

from app.machine import machine
from app.run.loop import run_scenario
from app.run.scenario import Scenario


def bench_loop(scenario: Scenario, text: str, record_path: Path) -> dict:
    """Run the scenario with both cameras and recording on; real-time factor and section shares."""
    result = run_scenario(scenario, text, record_path)
    loop_wall = sum(result.sections.values())
    return {
        "real_time_factor": result.real_time_factor,
        # the loop's wall time over its physics alone: how much the cameras, estimate, control and recording add,
        # a figure that moves far less than the real-time factor with the machine's speed
        "loop_to_physics": loop_wall / max(result.sections["physics"], 1e-9),
        "sim_time_s": result.sim_time_s,
        "loop_wall_s": loop_wall,
        "wall_time_s": result.wall_time_s,
        "sections": {k: v / loop_wall for k, v in result.sections.items()},
        "section_seconds": result.sections,
        "outcome": result.outcome,
        "machine": machine(),
    }
