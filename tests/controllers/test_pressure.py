"""The pressure controller: ramps, regulates, respects the force limit, vents on NaN."""

from __future__ import annotations

import numpy as np
import pytest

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


def test_a_sensing_fault_holds_the_last_safe_pressure_and_never_raises_it() -> None:
    ctl = PressureController(PressureConfig(), P_MAX, force_limit_n=2.0)
    ctl.ramp(1.0)
    force = 0.0
    for _ in range(300):
        p = ctl.update(_estimate(force, contact=force > 0.1), 1 / 60)
        force = max(0.0, (p - 40e3) / 10e3)
    safe = ctl.command_pa
    faulty = ForceEstimate(0.0, 0.01, True, 0.0, fault="camera frames missing for 0.30 s")  # reads as 'no force'
    held = [ctl.update(faulty, 1 / 60) for _ in range(120)]
    assert max(held) <= safe + 1e-9 and min(held) == pytest.approx(safe)


def test_open_loop_ramps_to_its_schedule_and_holds_it() -> None:
    ctl = PressureController(PressureConfig(), P_MAX, force_limit_n=1.0)
    ctl.ramp(0.5)
    sched = ForceEstimate(0.0, 0.0, False, 0.0, pressure_pa=45e3)
    out = [ctl.update(sched, 1 / 60) for _ in range(300)]
    assert np.all(np.diff(out) >= 0) and out[-1] == pytest.approx(45e3)
    ctl.vent()
    assert ctl.update(sched, 1 / 60) == 0.0


def test_a_slip_raises_the_target_within_the_headroom() -> None:
    ctl = PressureController(PressureConfig(slip_raise=0.15, limit_headroom=0.75), P_MAX, force_limit_n=1.0)
    ctl.ramp(0.5)
    assert ctl.on_slip() and ctl.target_n == pytest.approx(0.65)
    assert ctl.on_slip() and ctl.target_n == pytest.approx(0.75)  # the headroom caps it
    assert not ctl.on_slip() and ctl.slips == 2
    assert PressureConfig().limit_headroom <= 0.8  # under a declared break force known to +-20 %


def test_the_touch_ramp_slows_under_a_low_force_limit() -> None:
    fast, slow = (PressureController(PressureConfig(), P_MAX, force_limit_n=f) for f in (5.0, 0.3))
    for ctl in (fast, slow):
        ctl.ramp(0.1)
        for _ in range(120):  # two seconds without contact
            ctl.update(_estimate(0.0, contact=False), 1 / 60)
    assert fast.command_pa > slow.command_pa > 0.25 * P_MAX
