"""The pressure regulator never delivers more than the gripper's limit."""

from __future__ import annotations

import numpy as np

from sim_cell.regulator import PressureRegulator, RegulatorConfig


def test_regulator_lags_rate_limits_and_clamps() -> None:
    reg = PressureRegulator(RegulatorConfig(), pressure_max_pa=80e3, rng=np.random.default_rng(0))
    reg.command(1e6)  # far above the limit
    assert reg.command_pa == 80e3
    dt = 1 / 240
    trace = [reg.step(dt) for _ in range(2400)]
    assert max(trace) <= 80e3
    steps = np.diff([0.0, *trace])
    assert steps.max() <= RegulatorConfig().rate_limit_pa_per_s * dt + 1e-6
    assert abs(trace[-1] - 80e3) < 100
    reg.command(float("nan"))  # a NaN command vents
    for _ in range(480):
        reg.step(dt)
    assert reg.pressure_pa < 100


def test_sensor_is_noisy_around_the_true_pressure() -> None:
    reg = PressureRegulator(RegulatorConfig(), pressure_max_pa=80e3, rng=np.random.default_rng(1))
    reg.pressure_pa = 40e3
    readings = np.array([reg.measure() for _ in range(2000)])
    assert 100 < readings.std() < 400
    assert abs(readings.mean() - 40e3) < 50
