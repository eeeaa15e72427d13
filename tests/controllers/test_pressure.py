"""The pressure controller: ramps, regulates, respects the force limit, vents on NaN."""

from __future__ import annotations

import numpy as np

from controllers.pressure import PressureConfig, PressureController, PressureMode
from perception.force.sources import ForceEstimate

P_MAX = 80e3


def _estimate(value: float, sigma: float = 0.05, contact: bool = True) -> ForceEstimate:
    return ForceEstimate(value, sigma**2, contact, 0.0)


def test_ramps_until_contact_then_regulates() -> None:
    ctl = PressureController(PressureConfig(), P_MAX, force_limit_n=4.0)
    ctl.ramp(2.0)
    p1 = ctl.update(_estimate(0.0, contact=False), 0.1)
    p2 = ctl.update(_estimate(0.0, contact=False), 0.1)
    assert p2 > p1 > 0
    ctl.update(_estimate(0.3), 0.1)
    assert ctl.mode is PressureMode.REGULATE


def test_regulates_a_monotone_plant_to_the_target() -> None:
    ctl = PressureController(PressureConfig(), P_MAX, force_limit_n=4.0)
    ctl.ramp(2.0)
    force = 0.0
    for _ in range(600):  # a plant whose force grows with pressure above 40 kPa
        p = ctl.update(_estimate(force, contact=force > 0.1), 1 / 60)
        force = max(0.0, (p - 40e3) / 10e3)
    assert abs(force - 2.0) < 0.1


def test_never_above_pressure_limit_and_backs_off_near_force_limit() -> None:
    ctl = PressureController(PressureConfig(), P_MAX, force_limit_n=2.0)
    ctl.ramp(10.0)  # asks for more than the limit allows
    assert ctl.target_n <= 0.9 * 2.0
    commands = [ctl.update(_estimate(0.0, contact=False), 0.05) for _ in range(200)]
    assert max(commands) <= P_MAX
    ctl.mode = PressureMode.REGULATE
    before = ctl.command_pa
    after = ctl.update(_estimate(1.95, sigma=0.1), 0.05)  # estimate + 2 sigma over the limit
    assert after < before


def test_nan_estimate_vents() -> None:
    ctl = PressureController(PressureConfig(), P_MAX, force_limit_n=4.0)
    ctl.ramp(2.0)
    for _ in range(20):
        ctl.update(_estimate(0.0, contact=False), 0.1)
    assert ctl.update(_estimate(float("nan")), 0.1) == 0.0
    assert np.isfinite(ctl.command_pa)
