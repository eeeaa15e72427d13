"""The arm: a KUKA LBR iiwa from pybullet_data with the gripper under its flange."""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pybullet_data

from sim_cell.interface import Pose

if TYPE_CHECKING:
    from sim_cell.grippers.base import Gripper

ARM_URDF = "kuka_iiwa/model.urdf"
FLANGE_LINK = "lbr_iiwa_link_7"
ARM_DOF = 7


def write_robot_urdf(gripper: Gripper, directory: Path) -> Path:
    """One URDF: the arm's links (meshes by absolute path) and the gripper's links under the flange."""
    return write_arm_urdf(gripper.spec.name, gripper.urdf(FLANGE_LINK), directory)


def write_arm_urdf(name: str, tool_xml: str, directory: Path) -> Path:
    """The arm's URDF with `tool_xml` (links and joints hung on FLANGE_LINK) under its flange."""
    data = Path(pybullet_data.getDataPath())
    text = (data / ARM_URDF).read_text()
    text = text.replace('filename="meshes/', f'filename="{data / "kuka_iiwa" / "meshes"}/')
    text = text.replace("</robot>", tool_xml + "\n</robot>")
    path = directory / f"gripcell_{name}.urdf"
    path.write_text(text)
    return path


def mount_xml(palm_offset_m: float = 0.045) -> str:
    """A tool flange for heads fixed on by constraints: a palm plate and a 'tcp' frame at its lower face."""
    inertial = ('<inertial><mass value="0.2"/><inertia ixx="1e-4" iyy="1e-4" izz="1e-4" ixy="0" ixz="0" iyz="0"/>'
                "</inertial>")
    return (
        f'<link name="palm">{inertial}<visual><origin xyz="0 0 0.01"/><geometry><box size="0.09 0.09 0.02"/>'
        '</geometry><material name="palm_grey"><color rgba="0.6 0.6 0.65 1"/></material></visual></link>'
        f'<joint name="palm_mount" type="fixed"><parent link="{FLANGE_LINK}"/><child link="palm"/>'
        f'<origin xyz="0 0 {palm_offset_m}" rpy="0 0 0"/></joint>'
        '<link name="tcp"><inertial><mass value="0.001"/><inertia ixx="1e-7" iyy="1e-7" izz="1e-7" ixy="0" ixz="0" '
        'iyz="0"/></inertial></link>'
        '<joint name="tcp_joint" type="fixed"><parent link="palm"/><child link="tcp"/>'
        '<origin xyz="0 0 0.02" rpy="0 0 0"/></joint>'
    )


def drive_arm(pb: Any, client: int, robot: int, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, ahead_s: float) -> None:
    """Drive the arm's position servos to the setpoint (q, qd, qdd) extrapolated ahead_s (s) along its curve.

    The servo interpolates between control ticks: a target that jumps once per control period kicks
    the arm every tick (measured: 30 m/s^2 rms at the TCP while lifting), which shakes a held object
    out of a soft grip; following the setpoint's acceleration too keeps the executed jerk near the move's."""
    pb.setJointMotorControlArray(
        robot, list(range(ARM_DOF)), pb.POSITION_CONTROL,
        targetPositions=(q + qd * ahead_s + 0.5 * qdd * ahead_s**2).tolist(),
        targetVelocities=(qd + qdd * ahead_s).tolist(), forces=[320.0] * ARM_DOF, positionGains=[0.4] * ARM_DOF,
        velocityGains=[1.0] * ARM_DOF, physicsClientId=client,
    )


def link_indices(pb: Any, body: int, client: int) -> dict[str, int]:
    """Link name -> index (the base is -1)."""
    names = {pb.getBodyInfo(body, physicsClientId=client)[0].decode(): -1}
    for j in range(pb.getNumJoints(body, physicsClientId=client)):
        names[pb.getJointInfo(body, j, physicsClientId=client)[12].decode()] = j
    return names


def joint_indices(pb: Any, body: int, client: int) -> dict[str, int]:
    """Joint name -> index."""
    return {
        pb.getJointInfo(body, j, physicsClientId=client)[1].decode(): j
        for j in range(pb.getNumJoints(body, physicsClientId=client))
    }


class ArmKinematics:
    """Inverse kinematics on a private copy of the robot, so solving never touches the cell's state."""

    def __init__(self, pb: Any, urdf: Path, tcp_link: str, flags: int) -> None:
        self._pb = pb
        self._client = pb.connect(pb.DIRECT)
        self._body = pb.loadURDF(str(urdf), useFixedBase=True, flags=flags, physicsClientId=self._client)
        self._tcp = link_indices(pb, self._body, self._client)[tcp_link]
        self._movable = [
            j
            for j in range(pb.getNumJoints(self._body, physicsClientId=self._client))
            if pb.getJointInfo(self._body, j, physicsClientId=self._client)[2] != pb.JOINT_FIXED
        ]
        info = [pb.getJointInfo(self._body, j, physicsClientId=self._client) for j in self._movable]
        self.lower = np.array([i[8] for i in info])
        self.upper = np.array([i[9] for i in info])

    def solve(self, target: Pose, seed_q: np.ndarray, iterations: int = 8) -> tuple[np.ndarray, float]:
        """Joint angles (rad) that put the TCP on target, and the residual position error (m)."""
        pb, c = self._pb, self._client
        q = np.concatenate([seed_q, np.zeros(len(self._movable) - ARM_DOF)])
        rest = q.tolist()
        ranges = (self.upper - self.lower).tolist()
        for _ in range(iterations):
            for j, v in zip(self._movable, q):
                pb.resetJointState(self._body, j, v, physicsClientId=c)
            q = np.array(
                pb.calculateInverseKinematics(
                    self._body, self._tcp, target.position, target.orientation,
                    lowerLimits=self.lower.tolist(), upperLimits=self.upper.tolist(),
                    jointRanges=ranges, restPoses=rest, maxNumIterations=50,
                    residualThreshold=1e-6, physicsClientId=c,
                )
            )
            q = np.clip(q, self.lower, self.upper)
        for j, v in zip(self._movable, q):
            pb.resetJointState(self._body, j, v, physicsClientId=c)
        reached = np.array(pb.getLinkState(self._body, self._tcp, computeForwardKinematics=True, physicsClientId=c)[4])
        return q[:ARM_DOF], float(np.linalg.norm(reached - np.asarray(target.position)))

    def close(self) -> None:
        self._pb.disconnect(physicsClientId=self._client)


def temp_dir() -> Path:
    """A per-process folder for generated URDFs."""
    return Path(tempfile.mkdtemp(prefix="gripcell_"))
