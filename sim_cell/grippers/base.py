"""What every gripper in the cell provides: its links, its actuation, its spec."""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any

import numpy as np

from sim_cell.interface import GripperSpec, HeadReading, VisualShape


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
    pad_spin_friction_m: float = 0.001  # torsional friction of a finger's contact patch (m; Bullet multiplies it by
    # the object's friction). Point contacts alone left the two fingers a hinge: a paper cup held at 0.6 N swung
    # about the squeeze axis to 47 degrees in the carry and fell over when let go. The value is chosen by trial, not
    # from a patch's size: 1 to 4 mm all kept the cup upright, and from 2 mm the soft sponge's load cell read 11 % over
    # what its springs carry (4 mm, the jaws' pads' value: 16 %), so the smallest

    # ----- what a head mounted by constraints does (the finger chains live in the robot's URDF) -----
    def mount(self, pb: Any, client: int, robot: int, tcp_link: int, rng: np.random.Generator) -> None:  # noqa: B027
        """Build what hangs under the tool frame by constraints; nothing for a chain in the URDF."""

    def tare(self) -> None:  # noqa: B027
        """Zero the head's own force sensors on the head hanging free; nothing without them."""

    def command(self, grip: float) -> None:  # noqa: B027
        """Take a grip command in the actuator's unit; a pressure-driven gripper leaves it to the regulator."""

    def on_step(self, h: float, obj: int) -> None:  # noqa: B027
        """Per physics step actuation of a head (suction, the pump); nothing by default."""

    def reading(self) -> HeadReading | None:
        """The head's own sensors this tick; None for a finger chain (it has the pressure sensor only)."""
        return None

    def bodies(self) -> list[int]:
        """PyBullet bodies of a head mounted by constraints (not part of the robot)."""
        return []

    def measured_pressure_pa(self) -> float:
        """A head's own pressure sensor (the bed's vacuum) (Pa); a finger chain's is the cell's regulator."""
        return 0.0

    def true_force_n(self, pb: Any, client: int, obj: int) -> float | None:  # noqa: ARG002
        """The true grip force on the object (N), for a head mounted by constraints; None: the finger chain's squeeze."""
        return None

    def visuals(self) -> list[VisualShape]:
        """Visuals of a head mounted by constraints, hung on the named frames; the URDF's links give the rest."""
        return []
