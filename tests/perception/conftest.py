"""Shared fixtures of the perception tests."""

from __future__ import annotations

import numpy as np
import pytest

from controllers.grasp import top_down
from controllers.motion import JointMove, MotionLimits, Setpoint
from sim_cell.interface import ArmSetpoint, Command, Observation
from sim_cell.world import CellConfig, SimCell


@pytest.fixture(scope="module")
def grip() -> tuple[SimCell, list[Observation], list[float]]:
    """A real grip of the default cell's test object: down to it, then the pressure ramped to 60 kPa and held.

    Every control tick's observation, with the wrist frame (and the frames) at the camera's 30 Hz, and the
    pressure command sent before it (Pa)."""
    with SimCell(CellConfig()) as cell:
        run, commands = [cell.observe(True, False, frames=True)], [0.0]

        def step(arm: ArmSetpoint | None, pressure_pa: float) -> None:
            cell.act(Command(arm, pressure_pa))
            cell.step()
            wrist = len(run) % 2 == 0  # the 30 Hz camera at the 60 Hz control rate
            run.append(cell.observe(wrist, False, frames=wrist))
            commands.append(pressure_pa)

        target = top_down(np.array(cell.object.start_pose.position), cell.object.grip_yaw_rad)
        move = JointMove(Setpoint(run[0].arm_q, np.zeros(7), np.zeros(7)), cell.inverse_kinematics(target, run[0].arm_q),
                         MotionLimits(), cell.control_dt_s)
        while not move.finished:
            s = move.update()
            step(ArmSetpoint(s.q, s.qd), 0.0)
        for k in range(240):  # 25 kPa/s up to 60 kPa, then held: 4 s in all
            step(None, min(60e3, 25e3 * (k + 1) * cell.control_dt_s))
        yield cell, run, commands
