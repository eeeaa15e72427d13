"""The padded chain at dt = 1/240 grips within 0.5 % of a ten-times-finer reference (slow: run with -m slow).

Measured 2026-12-17 (x86_64, 2 cores): 3.9684 N against 3.9685 N at 60 kPa, 8.2320 N against 8.2321 N at 75 kPa."""

from __future__ import annotations

import numpy as np
import pytest

from sim_cell.world import CellConfig, SimCell
from tests.sim_cell.test_origami import _hold, _move_to_grasp


def _steady_force(physics_hz: float, pressure_pa: float) -> float:
    with SimCell(CellConfig(object="test-flat-20", physics_hz=physics_hz)) as cell:
        _move_to_grasp(cell)
        forces = _hold(cell, pressure_pa, 2.0)
        return float(np.mean(forces[-30:]))


@pytest.mark.slow
@pytest.mark.parametrize("pressure_pa", [60e3, 75e3])
def test_grip_at_240_hz_matches_2400_hz_reference(pressure_pa: float) -> None:
    coarse, fine = _steady_force(240.0, pressure_pa), _steady_force(2400.0, pressure_pa)
    print(f"P={pressure_pa / 1e3:.0f} kPa: 240 Hz {coarse:.4f} N, 2400 Hz {fine:.4f} N, "
          f"difference {abs(coarse - fine) / fine * 100:.2f} %")
    assert abs(coarse - fine) / fine < 0.005
