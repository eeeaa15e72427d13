"""The pipelined loop (the wrist frames rendered on the other core) runs the same grasp as the sequential one, with
every camera frame one period old when the estimate gets it."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from app.run import loop
from app.run.loop import run_scenario
from app.run.scenario import load_scenario, scenario_path

TIMING = {"wall_time_s", "sections", "real_time_factor", "plan_s", "pipelined", "frames_by_worker"}


def _run(name: str, pipelined: bool, monkeypatch: pytest.MonkeyPatch) -> tuple[dict, list[tuple[float, float]]]:
    """The run's result and, for each wrist frame the force pipeline got, (the tick's stamp, the frame's stamp)."""
    seen: list[tuple[float, float]] = []
    make = loop.make_pipeline

    def watched(*args, **kwargs):  # noqa: ANN002, ANN003, ANN202
        pipeline = make(*args, **kwargs)
        update = pipeline.update

        def tap(obs, command):  # noqa: ANN001, ANN202
            if obs.wrist is not None:
                seen.append((obs.stamp_s, obs.wrist.stamp_s))
            return update(obs, command)

        pipeline.update = tap
        return pipeline

    with monkeypatch.context() as m:
        m.setattr(loop, "make_pipeline", watched)
        result = run_scenario(load_scenario(scenario_path(name)), "", None, pipelined=pipelined)
    return result.to_json(), seen


@pytest.mark.parametrize("name", ["pick-and-place", pytest.param("fragile", marks=pytest.mark.slow)])
def test_pipelined_and_sequential_loops_run_the_same_grasp(name: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """The default scenario and the fragile one (both on OriGripNet, the wrist frames): every field of the result
    but the timing is the same both ways, the worker rendered the frames pipelined, and each frame reached the
    estimate one wrist period (1/30 s) after it was taken."""
    piped, seen = _run(name, True, monkeypatch)
    sequential, seen_sequential = _run(name, False, monkeypatch)
    assert piped["outcome"] == "success", piped["reason"]
    assert piped["frames_by_worker"] > 0.5 * len(seen) and sequential["frames_by_worker"] == 0  # the first frames
    # are rendered here while the worker builds its cell
    assert {k: v for k, v in piped.items() if k not in TIMING} == {k: v for k, v in sequential.items()
                                                                   if k not in TIMING}
    assert seen == seen_sequential
    ages = np.array([now - taken for now, taken in seen[1:]])  # the first frame is the loop's start, taken then
    assert np.allclose(ages, 1 / 30), f"frame ages {sorted(set(np.round(ages, 4)))}"
    assert np.isclose(piped["camera_latency_s"], 1 / 30)


@pytest.mark.slow
def test_a_loop_whose_camera_worker_cannot_start_renders_on_the_control_core(monkeypatch: pytest.MonkeyPatch) -> None:
    """The worker fails to build its cell (one line says so): the control core renders every frame, to the same result."""
    scenario = load_scenario(scenario_path("pick-and-place"))
    reference = run_scenario(scenario, "", None, pipelined=False).to_json()
    import sim_cell.camera_stream as stream

    class Broken(stream._Worker):
        def __init__(self, config) -> None:  # noqa: ANN001
            super().__init__(dataclasses.replace(config, object="no-such-object"))

    monkeypatch.setattr(stream, "_Worker", Broken)
    result = run_scenario(scenario, "", None, pipelined=True).to_json()
    assert result["frames_by_worker"] == 0
    assert {k: v for k, v in result.items() if k not in TIMING} == {k: v for k, v in reference.items()
                                                                    if k not in TIMING}
