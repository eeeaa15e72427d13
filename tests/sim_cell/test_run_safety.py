"""Whole-run safety: bounded joint speeds, pressure and force under their limits."""

from __future__ import annotations

from app.run.loop import RunResult


def test_finger_joint_speeds_stay_bounded(default_run: tuple[RunResult, object]) -> None:
    result, _ = default_run
    assert result.peak_finger_speed_rad_s < 15.0


def test_pressure_and_force_never_above_their_limits(default_run: tuple[RunResult, object]) -> None:
    result, _ = default_run
    assert result.grip_unit == "kPa" and result.grip_range[1] <= 80.0 + 1.5  # the limit, plus the sensor's noise on readings
    assert result.peak_force_true_n <= result.force_limit_n
    assert not result.broken and not result.dropped
