"""The typed boundary between a cell (simulated or real) and everything that drives it.

Nothing in here knows about PyBullet: controllers, perception and the app talk to a
cell only through `Cell` and the frozen dataclasses below.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np


@dataclass(frozen=True)
class Pose:
    """A rigid pose: position (m) and orientation quaternion (x, y, z, w)."""

    position: tuple[float, float, float]
    orientation: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)


@dataclass(frozen=True)
class CameraFrame:
    """One camera image: rgb (H, W, 3) uint8, optional depth (H, W) float32 in m."""

    rgb: np.ndarray
    depth: np.ndarray | None
    stamp_s: float  # sim time at capture (s)
    pose: Pose  # camera pose in the world; the camera looks along its +z
    intrinsics: np.ndarray  # 3x3 pinhole matrix (pixels)


@dataclass(frozen=True)
class Observation:
    """Everything a cell reports on one control tick."""

    stamp_s: float  # sim time (s)
    arm_q: np.ndarray  # arm joint positions (rad), shape (dof,)
    arm_qd: np.ndarray  # arm joint velocities (rad/s), shape (dof,)
    tcp_pose: Pose  # tool centre point: between the fingertips at rest
    finger_q: np.ndarray  # gripper joint positions (rad or m), shape (fingers, joints)
    finger_qd: np.ndarray  # gripper joint velocities, same shape
    pressure_measured_pa: float  # regulator's sensor reading, with noise (Pa)
    wrist: CameraFrame | None  # None when this tick had no wrist frame
    overhead: CameraFrame | None  # None when this tick had no overhead frame
    frames: dict[str, Pose] | None  # world pose of every named frame ("arm/link3", ...), when asked for
    # Ground truth: only the oracle force source, labels and evaluation may read these.
    load_cell_force_n: float  # true grip force along the squeeze axis (N)
    object_pose: Pose  # true object pose
    markers_m: np.ndarray | None = None  # true world positions of the gripper's joint markers, (fingers, markers, 3) (m)


@dataclass(frozen=True)
class VisualShape:
    """One piece of a frame's visual geometry, for viewers."""

    frame: str  # the frame it hangs on ("arm/link3", "gripper/finger0/joint1", "object", "table")
    kind: str  # "mesh", "box", "sphere" or "cylinder"
    size: tuple[float, ...]  # box: full extents; sphere: (radius,); cylinder: (length, radius); mesh: scale
    mesh_path: str | None  # mesh file for kind "mesh"
    rgba: tuple[float, float, float, float]
    local: Pose  # pose in the frame


@dataclass(frozen=True)
class ArmSetpoint:
    """One jerk-limited joint setpoint for the arm (rad, rad/s)."""

    q: np.ndarray
    qd: np.ndarray


@dataclass(frozen=True)
class Command:
    """What a controller sends to the cell on one control tick."""

    arm: ArmSetpoint | None  # None holds the last setpoint
    pressure_pa: float  # pressure setpoint for the regulator (Pa)


@dataclass(frozen=True)
class GripperSpec:
    """What a controller may know about the mounted gripper."""

    name: str
    pressure_max_pa: float  # the gripper's pressure limit (Pa)
    fingers: int
    joints_per_finger: int
    opening_m: float  # free span between fingertips at zero pressure (m)
    rest_pa: tuple[float, ...] = ()  # pressures (Pa) at which the free rest angles are tabulated
    rest_rad: tuple[tuple[float, ...], ...] = ()  # free rest angle phi(P) of every finger joint (flat) at each


@dataclass(frozen=True)
class ObjectSpec:
    """What the cell fixture tells a controller about the object it placed."""

    name: str
    half_extents_m: tuple[float, float, float]  # axis-aligned bounding half sizes (m)
    start_pose: Pose  # where the fixture placed it: the bounding-box centre (m)
    grip_yaw_rad: float  # world yaw of the axis to squeeze it along (rad)
    force_limit_n: float  # grip force it tolerates (N)
    break_force_n: float | None  # breaks above this true force (N); None: unbreakable


@dataclass(frozen=True)
class TopGrasp:
    """A vertical grasp in the world: where the head goes, how it turns, how far the jaws open."""

    x_m: float
    y_m: float
    top_z_m: float  # highest surface under the head's footprint (m), from the depth image
    yaw_rad: float  # head yaw about world z; the jaws close along the head's x axis (rad)
    opening_m: float = 0.0  # jaw span to open to before descending (m); 0: fully open


class Cell(Protocol):
    """A grasping cell: an arm, a gripper, cameras and one object."""

    control_dt_s: float
    arm_dof: int
    gripper: GripperSpec
    object: ObjectSpec

    def reset(self) -> Observation: ...

    def act(self, command: Command) -> None: ...

    def step(self) -> None: ...

    def observe(self, wrist: bool, overhead: bool, frames: bool = False) -> Observation: ...

    def visual_shapes(self) -> list[VisualShape]: ...

    def inverse_kinematics(self, tcp_pose: Pose, seed_q: np.ndarray) -> np.ndarray: ...

    def close(self) -> None: ...
