"""The arm-mounted cell for top-down grippers: the trial world with the arm, a head on its flange.

`gripcell run --gripper auto|jamming|parallel` runs here: the overhead camera sees the object in
its random pose, the planner picks the gripper and the rectangle, and the arm carries the chosen
head through a jerk-limited pick and place. The head hangs on the palm by constraints (the
jamming bed is nine multibodies), driven by the same models as the trial cell.
"""

from __future__ import annotations

import shutil

import numpy as np

from sim_cell._pybullet import pb
from sim_cell.arm import ARM_DOF, ArmKinematics, drive_arm, link_indices, mount_xml, temp_dir, write_arm_urdf
from sim_cell.grasp_trial import HEADS, GraspTrialCell, TrialConfig, TrialHead
from sim_cell.interface import CameraFrame, Command, Pose

ARM_BASE = (-0.55, 0.0, 0.0)  # the arm stands off the table's edge; the object is near the origin
HOME_TCP = Pose((-0.2, 0.0, 0.35), (1.0, 0.0, 0.0, 0.0))  # pointing down, out of the overhead camera's view
FLIP = (1.0, 0.0, 0.0, 0.0)  # the head frame is z up; the palm's z points down


class TopPickCell(GraspTrialCell):
    """The trial world, an arm and one head. `act` takes an arm setpoint and a grip command."""

    def __init__(self, config: TrialConfig, gripper: str, physics_hz: float = 240.0, control_hz: float = 60.0) -> None:
        super().__init__(config)
        if gripper not in HEADS:
            raise KeyError(f"unknown head {gripper!r} (known: {', '.join(HEADS)})")
        self.gripper_name = gripper
        self.substeps = max(1, round(physics_hz / control_hz))
        self.control_dt_s = self.substeps / physics_hz
        self.arm_dof = ARM_DOF
        self._tmp = temp_dir()
        self._urdf = write_arm_urdf(f"top_{gripper}", mount_xml(), self._tmp)
        flags = pb.URDF_USE_INERTIA_FROM_FILE
        self.kinematics = ArmKinematics(pb, self._urdf, "tcp", flags)
        self.robot = pb.loadURDF(str(self._urdf), ARM_BASE, useFixedBase=True, flags=flags, physicsClientId=self._c)
        self._links = link_indices(pb, self.robot, self._c)
        q, _ = self.kinematics.solve(self._local(HOME_TCP), np.array([0.0, 0.5, 0.0, -1.4, 0.0, 1.2, 0.0]))
        for j, v in enumerate(q):
            pb.resetJointState(self.robot, j, v, physicsClientId=self._c)
        self._target = (q.copy(), np.zeros(ARM_DOF))
        self._since_s = 0.0
        self.head: TrialHead = HEADS[gripper](self._c)
        self.head.mount(self.robot, self._links["tcp"], ((0.0, 0.0, 0.0), FLIP))
        self.head.release()
        self.sim_time_s = 0.0
        self._gripping = False
        for _ in range(60):  # let the head settle on its constraints
            self._physics_step()
        self.sim_time_s = 0.0

    def _local(self, pose: Pose) -> Pose:
        """A world pose in the arm's base frame (the IK copy stands at the origin)."""
        return Pose(tuple(float(a - b) for a, b in zip(pose.position, ARM_BASE)), pose.orientation)

    def inverse_kinematics(self, tcp_pose: Pose, seed_q: np.ndarray) -> np.ndarray:
        """Arm joint angles (rad) that put the head frame on tcp_pose (world); ValueError beyond 5 mm."""
        q, err = self.kinematics.solve(self._local(tcp_pose), seed_q)
        if err > 0.005:
            raise ValueError(f"pose {tcp_pose.position} out of reach (IK error {err * 1000:.1f} mm)")
        return q

    def arm_q(self) -> np.ndarray:
        return np.array([s[0] for s in pb.getJointStates(self.robot, range(ARM_DOF), physicsClientId=self._c)])

    def tcp_pose(self) -> Pose:
        state = pb.getLinkState(self.robot, self._links["tcp"], computeForwardKinematics=True, physicsClientId=self._c)
        return Pose(tuple(state[4]), tuple(state[5]))

    def object_pose(self) -> Pose:
        pos, orn = pb.getBasePositionAndOrientation(self.object, physicsClientId=self._c)
        return Pose(tuple(pos), tuple(orn))

    def act(self, command: Command) -> None:
        """An arm setpoint (None holds) and a grip command (above zero grips, zero releases)."""
        if command.arm is not None:
            self._target = (np.asarray(command.arm.q, float), np.asarray(command.arm.qd, float))
            self._since_s = 0.0
        grip = command.pressure_pa > 0.0
        if grip != self._gripping:
            (self.head.grip if grip else self.head.release)()
            self._gripping = grip

    def prepare(self, grasp) -> None:  # noqa: ANN001 - a TopGrasp
        """Ready the head for the planned grasp (the jaws open to its span)."""
        self.head.prepare(grasp)

    def step(self) -> None:
        """One control period of physics."""
        for _ in range(self.substeps):
            self._physics_step()

    def _physics_step(self) -> None:
        drive_arm(pb, self._c, self.robot, *self._target, self._since_s)  # interpolated between ticks, as in SimCell
        self._since_s += 1.0 / self.config.physics_hz
        self.head.on_step(self.object)
        pb.stepSimulation(physicsClientId=self._c)
        self.sim_time_s += 1.0 / self.config.physics_hz

    def camera(self) -> CameraFrame:
        """The overhead frame as it is now (the arm and head in view when they are)."""
        return self._render_overhead(self.sim_time_s)

    def close(self) -> None:
        if self._c is not None:
            self.kinematics.close()
            shutil.rmtree(self._tmp, ignore_errors=True)
        super().close()
