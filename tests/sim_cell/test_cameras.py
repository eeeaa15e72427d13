"""The cell's cameras: what the overhead camera's shortcut leaves out is what it could not see."""

from __future__ import annotations

import numpy as np
import pytest

from sim_cell import cameras
from sim_cell._pybullet import pb
from sim_cell.arm import ARM_DOF
from sim_cell.interface import Pose
from sim_cell.world import CellConfig, SimCell, background_rgba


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


def _table_drawn_first(cell: SimCell) -> np.ndarray:
    """The wrist frame with the table drawn first, as the collision body's own visual, and its late look hidden."""
    c, rgba = cell._client, background_rgba(cell.config.background)
    pb.changeVisualShape(cell._table, -1, rgbaColor=rgba, physicsClientId=c)
    pb.changeVisualShape(cell._table_look, -1, rgbaColor=(*rgba[:3], 0.0), physicsClientId=c)
    rgb = cell._render_wrist().rgb
    pb.changeVisualShape(cell._table, -1, rgbaColor=(*rgba[:3], 0.0), physicsClientId=c)
    pb.changeVisualShape(cell._table_look, -1, rgbaColor=rgba, physicsClientId=c)
    return rgb


@pytest.mark.parametrize("background", ["white", "black"])
def test_the_table_drawn_last_looks_as_the_table_drawn_first(background: str) -> None:
    """The table's look, a body of its own made after the others (after a tool change too, for its speed: `gripcell
    bench loop`), gives the wrist frame pixel for pixel as the table drawn first did (the fingers and object over it)."""
    with SimCell(CellConfig(object="test-flat-20", background=background)) as cell:
        for gripper in ("origami3", "parallel"):
            cell.change_gripper(gripper)
            _arm_at(cell, (0.55, -0.02, 0.12))
            late = cell._render_wrist().rgb
            table = np.abs(late.astype(int) - np.array(background_rgba(background)[:3]) * 255).max(axis=-1) < 30
            assert 0.2 < table.mean() < 0.98, f"{gripper}: the table fills {table.mean():.0%} of the frame"
            assert np.array_equal(late, _table_drawn_first(cell)), f"{gripper}: the frames differ"
