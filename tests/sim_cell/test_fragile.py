"""The fragile suite: its data file, breaking on the true force, any URDF made fragile."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from sim_cell.interface import Command
from sim_cell.objects import FRAGILE_SUITE, OBJECTS
from sim_cell.objects.catalog import load_fragile
from sim_cell.world import BROKEN_RGBA, CellConfig, SimCell


def test_suite_spans_easy_to_hard() -> None:
    limits = [OBJECTS[n].break_force_n for n in FRAGILE_SUITE]
    assert len(FRAGILE_SUITE) >= 8
    assert min(limits) <= 0.3 and max(limits) >= 5.0
    assert all(OBJECTS[n].force_limit_n == OBJECTS[n].break_force_n for n in FRAGILE_SUITE)


def test_a_malformed_suite_file_names_the_entry_and_field(tmp_path: Path) -> None:
    bad = tmp_path / "fragile.yaml"
    bad.write_text("objects:\n  - {name: x, shape: cone, size: [0.02], mass_kg: 0.01, friction: 1, break_force_n: 1,"
                   " rgba: [1, 1, 1, 1]}\n")
    with pytest.raises(ValueError, match=r"objects\[0\]: field 'shape'"):
        load_fragile(bad)
    bad.write_text("objects:\n  - {name: x}\n")
    with pytest.raises(ValueError, match=r"objects\[0\]: expected the fields"):
        load_fragile(bad)


def _squeeze(config: CellConfig, pressure_pa: float, seconds: float = 2.0) -> tuple[SimCell, list[float], np.ndarray]:
    """Close the fingers on the object at its grasp height and hold a pressure; the cell, forces and last image."""
    from app.force.collect import _Arm
    from controllers.grasp import top_down
    from controllers.motion import MotionLimits
    from sim_cell.interface import Pose

    cell = SimCell(config)
    arm = _Arm(cell, cell.observe(wrist=False, overhead=False).arm_q)
    centre = np.array(cell.object.start_pose.position)
    grasp = top_down(centre + [0, 0, 0.006], cell.object.grip_yaw_rad)
    for pose in (Pose(tuple(centre + [0, 0, 0.12]), grasp.orientation), grasp):  # above it, then down: Ruckig moves
        arm.go(pose, MotionLimits())
        while not arm.done:
            cell.act(Command(arm.tick(), 0.0))
            cell.step()
    forces = []
    for _ in range(int(seconds / cell.control_dt_s)):
        cell.act(Command(None, pressure_pa))
        cell.step()
        forces.append(cell.observe(wrist=False, overhead=False).load_cell_force_n)
    return cell, forces, cell.observe(wrist=True, overhead=False).wrist.rgb


def test_an_object_breaks_above_its_break_force_and_shows_it() -> None:
    cell, forces, rgb = _squeeze(CellConfig(object="cream-puff"), 70e3)
    try:
        assert max(forces) > 0.3
        assert cell.broken and cell.broken_at_s is not None
        broken = np.all(np.abs(rgb.astype(int) - np.array(BROKEN_RGBA[:3]) * 255) < 30, axis=-1)
        assert broken.sum() > 50  # the wrist camera sees the crushed colour
    finally:
        cell.close()


def test_below_its_break_force_it_stays_whole() -> None:
    cell, forces, _ = _squeeze(CellConfig(object="sponge"), 60e3)
    try:
        assert 0.1 < max(forces) < 5.0 and not cell.broken
    finally:
        cell.close()


def test_any_urdf_can_be_made_fragile_with_a_mass() -> None:
    cell = SimCell(CellConfig(object="cube_small.urdf", break_force_n=0.7, object_mass_kg=0.02))
    try:
        assert cell.object.break_force_n == 0.7 and cell.object.force_limit_n == 0.7
        from sim_cell._pybullet import pb

        assert pb.getDynamicsInfo(cell._object, -1, physicsClientId=cell._client)[0] == pytest.approx(0.02)
    finally:
        cell.close()
    with pytest.raises(ValueError, match="positive"):
        SimCell(CellConfig(object="cube_small.urdf", break_force_n=-1.0))
