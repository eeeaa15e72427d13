"""What a real cell adds: the wrist camera's noise and exposure, a grained table, break forces off their declared."""

from __future__ import annotations

import numpy as np
import pytest

from perception.grasp.planner import OBJECT_COLOUR_DELTA, TABLE_RGB
from sim_cell.interface import CameraFrame, Pose
from sim_cell.realism import SensorConfig, WristSensor, drawn_break_force
from sim_cell.world import CellConfig, SimCell

REAL = SensorConfig(noise_sigma=3.0, exposure_spread=0.15, exposure_swing=0.1)


def _frame(stamp_s: float, value: int = 120) -> CameraFrame:
    return CameraFrame(np.full((64, 64, 3), value, np.uint8), None, stamp_s, Pose((0, 0, 0)), np.eye(3))


def test_the_same_frame_always_comes_out_the_same_and_the_next_one_not() -> None:
    """By its stamp: a frame rendered in the mirror process and one rendered on the control core get the same noise."""
    a, b = WristSensor(REAL, seed=3), WristSensor(REAL, seed=3)
    first = a.apply(_frame(1.0)).rgb
    np.testing.assert_array_equal(first, b.apply(_frame(1.0)).rgb)
    np.testing.assert_array_equal(first, a.apply(_frame(1.0)).rgb)
    assert not np.array_equal(first, a.apply(_frame(1.0 + 1 / 30)).rgb)
    residual = first.astype(float) - first.mean()
    assert residual.std() == pytest.approx(3.0, rel=0.1)  # the read noise
    assert 0.85 * 0.9 * 120 <= first.mean() <= 1.15 * 1.1 * 120  # the exposure within its bounds
    assert not SensorConfig().active  # the default adds nothing


def test_exposure_differs_between_runs_and_swings_within_one() -> None:
    gains = [WristSensor(REAL, seed=s).gain for s in range(20)]
    assert min(gains) >= 0.85 and max(gains) <= 1.15 and np.std(gains) > 0.03
    s = WristSensor(SensorConfig(exposure_swing=0.1), seed=0)
    means = [s.apply(_frame(t)).rgb.mean() for t in np.linspace(0, 4, 9)]
    assert max(means) - min(means) > 0.1 * 120


def test_the_break_force_is_drawn_around_the_declared_and_the_controller_is_told_the_declared() -> None:
    drawn = [drawn_break_force(1.0, 0.2, seed) for seed in range(50)]
    assert min(drawn) >= 0.8 and max(drawn) <= 1.2 and np.std(drawn) > 0.05
    assert drawn_break_force(1.0, 0.2, 7) == drawn_break_force(1.0, 0.2, 7)
    assert drawn_break_force(None, 0.2, 7) is None and drawn_break_force(1.0, 0.0, 7) == 1.0
    with SimCell(CellConfig(object="wafer", break_force_spread=0.2, seed=4)) as cell:
        assert cell.object.break_force_n == 0.5  # what the fixture tells a controller
        assert cell._breaks_at_n == pytest.approx(drawn_break_force(0.5, 0.2, 4))  # truth: the judge's


def test_a_grained_table_varies_in_the_wrist_camera_and_stays_the_planners_table() -> None:
    """The grain shows behind the fingers, and the overhead planner's background model still takes it for the table
    (its colour test: 40 of 255 off the empty table's colour is the object's)."""
    views = {}
    for grained in (False, True):
        with SimCell(CellConfig(table_texture=grained, object="wafer")) as cell:
            obs = cell.observe(True, True)
            views[grained] = obs
    flat, grain = (views[g].wrist.rgb[-20:, :, :].astype(float) for g in (False, True))  # the table below the fingers
    assert grain.std() > 2 * flat.std() + 1.0
    overhead = views[True].overhead.rgb.astype(int)
    table = np.abs(overhead - np.array(TABLE_RGB)).max(axis=-1)
    assert np.percentile(table, 90) < OBJECT_COLOUR_DELTA  # most of the frame is table, within the model
