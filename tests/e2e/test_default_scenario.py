"""The default scenario end to end through the command line, and its recording."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
from rerun.chunk import RrdReader

from app.run.inspect_rrd import summarise
from app.run.viewer import rerun_cli
from tests.conftest import HANG_GUARD_S

STREAMS = [
    "cameras/wrist/rgb", "cameras/overhead/rgb", "cameras/overhead/depth",
    "world/arm/link3", "world/gripper/palm", "world/gripper/finger0/joint1", "world/object",
    "arm/joints/setpoint", "arm/joints/measured",
    "grip/command", "grip/measured", "cameras/overhead/plan/rgb",
    "force/true", "force/limit", "force/contact", "state",
]


def test_cli_run_succeeds_and_recording_verifies(tmp_path: Path) -> None:
    rec = tmp_path / "run.rrd"
    proc = subprocess.run([sys.executable, "-m", "app.cli", "run", "--json", "--record", str(rec)],
                          capture_output=True, text=True, timeout=HANG_GUARD_S)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    result = json.loads(proc.stdout)
    for key in ("outcome", "reason", "states", "peak_force_true_n", "force_limit_n", "broken", "dropped",
                "sim_time_s", "wall_time_s", "recording"):
        assert key in result
    assert result["outcome"] == "success"
    verify = subprocess.run([rerun_cli(), "rrd", "verify", str(rec)], capture_output=True, text=True, timeout=HANG_GUARD_S)
    assert verify.returncode == 0 and "1 file verified without error" in verify.stdout + verify.stderr
    summary = summarise(rec)
    assert summary.outcome == "success"
    assert abs(summary.peak_force_true_n - result["peak_force_true_n"]) < 1e-6
    assert summary.force_limit_n == result["force_limit_n"]
    assert set(summary.states) == set(result["states"])


def test_recording_holds_every_stream(default_run) -> None:  # noqa: ANN001
    _, rec = default_run
    summary = summarise(rec)
    missing = [s for s in STREAMS if s not in summary.entities]
    assert not missing, missing
    assert summary.grip_range[1] > 20.0  # the pressure really rose


def test_an_unnamed_pybullet_object_reports_an_honest_outcome(tmp_path: Path) -> None:
    """An object the origami side grasp was never tuned on (by its short name): the outcome, the exit code and the
    reason agree with what the truth says happened."""
    proc = subprocess.run(
        [sys.executable, "-m", "app.cli", "run", "--object", "random_urdfs/512", "--json",
         "--record", str(tmp_path / "r.rrd")], capture_output=True, text=True, timeout=HANG_GUARD_S)
    result = json.loads(proc.stdout)
    placed = result["placed_error_m"] is not None and result["placed_error_m"] <= 0.03
    within = result["peak_force_true_n"] <= result["force_limit_n"]
    assert (result["outcome"] == "success") == (placed and within and not result["broken"]), result
    assert proc.returncode == (0 if result["outcome"] == "success" else 1)
    if result["outcome"] == "failure":
        assert result["reason"] and list(result["states"])[-1] == "failed", result
    if "no contact" in result["reason"]:  # the controller says it never touched it: the load cell must agree
        assert result["peak_force_true_n"] < 0.1 and not placed, result


def _palm_path(rec: Path) -> tuple[list[int], np.ndarray]:
    """The gripper palm's logged ticks and positions (m), as the viewer plays them back."""
    ticks, positions = [], []
    for chunk in RrdReader(str(rec)).stream():
        if str(chunk.entity_path) != "/world/gripper/palm" or chunk.is_static:
            continue
        batch = chunk.to_record_batch()
        column = next(n for n in batch.schema.names if n.endswith(":translation"))
        for tick, xyz in zip(batch.column("tick").to_pylist(), batch.column(column).to_pylist()):
            if xyz:
                ticks.append(tick)
                positions.append(xyz[0])
    order = np.argsort(ticks)
    return [ticks[i] for i in order], np.array(positions)[order]


def test_frames_move_at_the_wrist_cameras_rate(default_run) -> None:  # noqa: ANN001
    """The frame tree is recorded at every wrist frame to the run's end (it is sent in batches, the last one when the
    recording closes): the palm goes down to the object and up in the lift."""
    result, rec = default_run
    ticks, xyz = _palm_path(rec)
    assert len(ticks) == len(set(ticks)) and len(ticks) >= int(result.sim_time_s * 30) - 2, len(ticks)
    assert np.all(np.diff(ticks) == 2)  # the wrist camera's 30 Hz at the loop's 60 Hz
    assert xyz[:, 2].max() - xyz[:, 2].min() > 0.05  # it went down and came up


def _image_rows(rec: Path, entity: str) -> list[tuple[int, int, bytes, str]]:
    """An image entity's rows as the recording holds them: (tick, sim_time in ns, the buffer's bytes, its column)."""
    rows = []
    for chunk in RrdReader(str(rec)).stream():
        if str(chunk.entity_path) != entity or chunk.is_static:
            continue
        batch = chunk.to_record_batch()
        column = next(n for n in batch.schema.names if n.endswith(":buffer"))
        times_ns = batch.column("sim_time").cast("int64").to_pylist()
        for tick, t, buffer in zip(batch.column("tick").to_pylist(), times_ns, batch.column(column).to_pylist()):
            rows.append((tick, t, bytes(buffer[0]), column))
    return rows


def test_each_wrist_frame_is_recorded_at_its_taking_a_period_before_the_controller_got_it(default_run) -> None:  # noqa: ANN001
    """The wrist images (sent as columns, the last batch when the recording closes): one per wrist period to the
    run's end, raw 128 x 128 RGB, each on `sim_time` at its taking, one wrist period before its `tick`."""
    result, rec = default_run
    rows = [(tick, t / 1e9, len(buffer)) for tick, t, buffer, _ in _image_rows(rec, "/cameras/wrist/rgb")]
    rows.sort()
    assert len(rows) >= int(result.sim_time_s * 30) - 2, len(rows)
    assert {size for _, _, size in rows} == {128 * 128 * 3}
    ages = [tick / 60 - t for tick, t, _ in rows[1:]]  # the first is the loop's start, taken then
    assert np.allclose(ages, 1 / 30, atol=1e-6), sorted(set(np.round(ages, 5)))


def test_the_overhead_depth_is_recorded_in_metres(default_run) -> None:  # noqa: ANN001
    """The depth images (float32 bytes in the recording's rows, the format and the metre once, static) read back as
    the table's and the object's distances from the camera 0.62 m above the table."""
    _, rec = default_run
    rows = _image_rows(rec, "/cameras/overhead/depth")
    assert all("DepthImage" in column for *_, column in rows), rows[0][3]  # the depth archetype's rows, under its
    # static format
    depths = [np.frombuffer(buffer, dtype=np.float32) for _, _, buffer, _ in rows]
    assert len(depths) > 10 and {d.size for d in depths} == {128 * 128}
    table = np.median(np.concatenate(depths))
    assert abs(table - 0.62) < 0.02, table  # most pixels see the table
