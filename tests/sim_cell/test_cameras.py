"""The cell's cameras: what the overhead camera's shortcut leaves out is what it could not see."""

from __future__ import annotations

import numpy as np
import pytest

from sim_cell import cameras
from sim_cell._pybullet import pb
from sim_cell.arm import ARM_DOF
from sim_cell.interface import Pose
from sim_cell.world import CellConfig, SimCell


def _fully_drawn(cell: SimCell) -> tuple[np.ndarray, np.ndarray]:
    """The overhead frame with every link of the arm handed to the renderer."""
    cell._show_arm(set(cell._arm_rgba))
    frame = cameras.render(pb, cell._client, cell.config.overhead, *cell._overhead_view(), 0.0)
    return frame.rgb, frame.depth


def _arm_at(cell: SimCell, tcp_xyz: tuple[float, float, float]) -> None:
    """The arm's joints set where its tool points down at tcp_xyz (m)."""
    q = cell.inverse_kinematics(Pose(tcp_xyz, (1.0, 0.0, 0.0, 0.0)), np.array([0.0, 0.5, 0.0, -1.4, 0.0, 1.2, 0.0]))
    for j, v in enumerate(q):
        pb.resetJointState(cell._robot, j, v, physicsClientId=cell._client)


@pytest.mark.parametrize("gripper", ["origami3", "parallel"])
def test_overhead_frame_hides_only_links_it_cannot_see(gripper: str) -> None:
    """At home and with the tool down over the pick area, the frame is pixel for pixel the fully drawn one, and the
    shortcut really leaves links out (at home) and really keeps the ones in view (over the object)."""
    with SimCell(CellConfig(gripper=gripper, object="test-flat-20")) as cell:
        for tcp, some_hidden in (((0.45, 0.20, 0.35), True), ((0.55, 0.0, 0.15), False)):
            _arm_at(cell, tcp)
            outside = [link for link in range(-1, ARM_DOF) if not cell._in_overhead_view(link)]
            inside = [link for link in range(-1, ARM_DOF) if cell._in_overhead_view(link)]
            if some_hidden:
                assert outside, "at home no arm link was left out: the test would prove nothing"
            else:
                assert inside, "over the object every arm link was left out"
            frame = cell._render_overhead()
            rgb, depth = _fully_drawn(cell)
            assert np.array_equal(frame.rgb, rgb), f"tool at {tcp}: {np.sum(frame.rgb != rgb)} values differ"
            assert np.array_equal(frame.depth, depth)


def test_a_wrist_frame_after_an_overhead_frame_hides_the_whole_arm() -> None:
    """Each camera sets the arm's visibility it needs: a wrist frame taken after an overhead one (which left the links
    in its view shown) is the wrist frame of a cell whose arm was never shown."""
    with SimCell(CellConfig()) as cell, SimCell(CellConfig()) as fresh:
        _arm_at(cell, (0.55, 0.0, 0.15))
        _arm_at(fresh, (0.55, 0.0, 0.15))
        cell._render_overhead()
        assert cell._arm_shown, "the overhead frame showed no link: the test would prove nothing"
        fresh._show_arm(set())
        assert np.array_equal(cell._render_wrist().rgb, fresh._render_wrist().rgb)
