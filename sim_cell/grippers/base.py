"""What every gripper in the cell provides: its links, its actuation, its spec."""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

from sim_cell.interface import GripperSpec


class Gripper(ABC):
    """A gripper: URDF links under the arm's flange and an actuation law per physics step."""

    @property
    @abstractmethod
    def spec(self) -> GripperSpec:
        """The public spec a controller may read."""

    @abstractmethod
    def urdf(self, parent_link: str) -> str:
        """URDF links and joints of the gripper, attached to `parent_link` of the arm."""

    @abstractmethod
    def finger_joint_names(self) -> list[list[str]]:
        """Joint names per finger, proximal first."""

    @abstractmethod
    def rest_angles(self, pressure_pa: float) -> np.ndarray:
        """Free rest positions phi(P) of every finger joint, shape (fingers, joints) (rad)."""

    @abstractmethod
    def joint_torques(self, pressure_pa: float, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Actuation torques (N m) for joint positions q and velocities qd, shape (fingers, joints)."""

    @abstractmethod
    def marker_colors(self) -> np.ndarray:
        """RGB (0..1) of the joint markers, shape (fingers, joints + 1, 3); the last is the tip."""

    def marker_points(self) -> list[list[tuple[int, tuple[float, float, float]]]]:
        """Per finger, each marker's (joint index in the finger, offset in that joint's link frame (m)).

        Same order as `marker_colors`; a gripper without markers returns no fingers.
        """
        return []

    tcp_link = "tcp"
    palm_link = "palm"
    pad_friction = 2.5  # fingertip lateral friction coefficient
