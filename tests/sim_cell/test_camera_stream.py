"""The loop's cameras: a mirror of the cell renders what the cell would, and the stream delivers each trigger's
frames one camera period later, the same whichever core rendered them."""

from __future__ import annotations

import dataclasses
import time

import numpy as np
import pytest

from sim_cell.camera_stream import CameraStream
from sim_cell.errors import SceneError
from sim_cell.interface import ArmSetpoint, Command, Pose, Shot
from sim_cell.world import CellConfig, SimCell

LATENCY = 2  # ticks: the default wrist camera (30 Hz) at the default control rate (60 Hz)
BUILD_GUARD_S = 600  # a guard against a worker that never builds, never a speed check


def _wait_for_worker(stream: CameraStream) -> None:
    """Until the worker has built its cell (it then takes every trigger it is free for)."""
    deadline = time.monotonic() + BUILD_GUARD_S
    while not stream._worker_free():
        assert stream._worker is not None, "the worker was dropped"
        assert time.monotonic() < deadline, "the worker never built its cell"
        time.sleep(0.01)


def _same(a: Shot, b: Shot) -> None:
    for name in ("wrist", "overhead"):
        fa, fb = getattr(a, name), getattr(b, name)
        assert (fa is None) == (fb is None), name
        if fa is not None:
            assert fa.stamp_s == fb.stamp_s and fa.pose == fb.pose, name
            assert np.array_equal(fa.intrinsics, fb.intrinsics), name
            assert np.array_equal(fa.rgb, fb.rgb), f"{name}: {np.sum(fa.rgb != fb.rgb)} values differ"
            assert (fa.depth is None and fb.depth is None) or np.array_equal(fa.depth, fb.depth), name


def _move(cell: SimCell, tick: int) -> None:
    """A control tick that changes what the cameras see: the arm swings towards a point over the object (into the
    overhead camera's view), the fingers inflate."""
    q = cell.observe(False, False).arm_q
    goal = cell.inverse_kinematics(Pose((0.55, 0.0, 0.2), (1.0, 0.0, 0.0, 0.0)), q)
    target = q + np.clip(goal - q, -0.02, 0.02)
    cell.act(Command(arm=ArmSetpoint(target, np.zeros_like(q)), grip=min(2000.0 * tick, 60_000.0)))
    cell.step()


@pytest.mark.parametrize("gripper", ["origami3", "parallel"])
def test_a_mirror_shows_what_the_cell_saw(gripper: str) -> None:
    """Posed from the cell's scene state, a second cell of the same config renders both cameras pixel for pixel as the
    cell did, through arm motion, a grip and the object breaking."""
    config = CellConfig(gripper=gripper, break_force_n=5.0)
    with SimCell(config) as cell, SimCell(config) as mirror:
        for tick in range(1, 61):
            _move(cell, tick)
            if tick == 40:
                cell._break()  # as a grip over its break force does: the object turns dark red
            if tick % 15 == 0:
                mirror.show(cell.scene())
                _same(cell.shoot(True, True), mirror.shoot(True, True))
        assert mirror.broken


def test_a_mirror_takes_the_cells_tool_change() -> None:
    with SimCell(CellConfig()) as cell, SimCell(CellConfig()) as mirror:
        cell.change_gripper("jamming")
        mirror.show(cell.scene())
        assert mirror.config.gripper == "jamming"
        _same(cell.shoot(True, True), mirror.shoot(True, True))


def test_a_scene_of_other_bodies_is_refused() -> None:
    with SimCell(CellConfig()) as cell, SimCell(CellConfig()) as mirror:
        scene = cell.scene()
        extra = dataclasses.replace(scene.bodies[-1], body=scene.bodies[-1].body + 1)
        with pytest.raises(SceneError, match="not this cell's"):
            mirror.show(dataclasses.replace(scene, bodies=(*scene.bodies, extra)))


def _stream(pipelined: bool, ticks: int = 40) -> tuple[list[tuple[int, Shot]], CameraStream]:
    """Each tick's delivered shot, with wrist frames triggered every LATENCY ticks and overhead every 12."""
    out = []
    with SimCell(CellConfig()) as cell, CameraStream(cell, LATENCY, pipelined) as stream:
        if pipelined:
            _wait_for_worker(stream)  # every trigger below may go to it
        for tick in range(ticks):
            shot = stream.deliver(tick)
            if shot is not None:
                out.append((tick, shot))
            stream.trigger(tick, tick % LATENCY == 0, tick % 12 == 0)
            _move(cell, tick + 1)
    return out, stream


def test_frames_arrive_a_camera_period_after_their_trigger_whoever_renders_them() -> None:
    """Pipelined (the worker rendering) and sequential deliver the same frames at the same ticks, each stamped with its
    trigger's time, one camera period before the tick it arrives at."""
    with SimCell(CellConfig()) as cell:
        dt = cell.control_dt_s
    piped, stream = _stream(pipelined=True)
    sequential, reference = _stream(pipelined=False)
    assert stream.rendered_there > 0 and reference.rendered_there == 0
    assert [t for t, _ in piped] == [t for t, _ in sequential] == list(range(LATENCY, 40, LATENCY))
    for (tick, a), (_, b) in zip(piped, sequential):
        _same(a, b)
        assert a.wrist is not None and np.isclose(a.wrist.stamp_s, (tick - LATENCY) * dt)
        assert a.markers_m is not None and np.array_equal(a.markers_m, b.markers_m)
        assert (a.overhead is not None) == ((tick - LATENCY) % 12 == 0)


def test_a_worker_that_dies_costs_its_frame_and_the_stream_goes_on(capfd: pytest.CaptureFixture[str]) -> None:
    """Killed mid-run, the worker's frame is lost (a dropped frame, which the controller's checks see), one line says
    so, and the control core renders every frame after it."""
    with SimCell(CellConfig()) as cell, CameraStream(cell, LATENCY, pipelined=True) as stream:
        _wait_for_worker(stream)
        stream.trigger(0, wrist=True, overhead=False)
        stream._worker._proc.kill()
        stream._worker._proc.wait()
        _move(cell, 1)
        assert stream.deliver(LATENCY) is not None
        assert stream.dropped == 1
        stream.trigger(LATENCY, wrist=True, overhead=False)
        _move(cell, LATENCY + 1)
        later = stream.deliver(2 * LATENCY)
    assert later is not None and later.wrist is not None and later.markers_m is not None
    err = capfd.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "camera worker dropped" in err[0], err  # one line, no traceback


def test_the_ticks_above_change_what_the_cameras_see() -> None:
    """A guard for the tests above: the arm moves and the fingers close, so equal frames there are not still ones."""
    with SimCell(CellConfig()) as cell:
        first = cell.shoot(True, True)
        for tick in range(1, 31):
            _move(cell, tick)
        later = cell.shoot(True, True)
        assert not np.array_equal(first.wrist.rgb, later.wrist.rgb)
        assert not np.array_equal(first.overhead.rgb, later.overhead.rgb)
