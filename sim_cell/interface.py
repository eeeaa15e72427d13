"""The typed boundary between a cell (simulated or real) and everything that drives it.

Nothing in here knows about PyBullet: controllers, perception and the app talk to a
cell only through `Cell` and the frozen dataclasses below.
"""

from __future__ import annotations

import enum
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
    pressure_measured_pa: float  # the actuator's pressure sensor, with noise: inflation (origami), vacuum (jamming) (Pa)
    wrist: CameraFrame | None  # None when this tick had no wrist frame
    overhead: CameraFrame | None  # None when this tick had no overhead frame
    frames: dict[str, Pose] | None  # world pose of every named frame ("arm/link3", ...), when asked for
    # Ground truth: only the oracle force source, labels and evaluation may read these.
    load_cell_force_n: float  # true grip force along the squeeze axis (N)
    object_pose: Pose  # true object pose
    markers_m: np.ndarray | None = None  # true world positions of the gripper's joint markers, (fingers, markers, 3) (m)
    head: HeadReading | None = None  # a rigid head's own sensors (jaw drive, wrist force-torque); None for the origami


@dataclass(frozen=True)
class Shot:
    """What one camera trigger took: the frames (each stamped with the trigger's sim time) and, as their labels,
    the markers' true positions at that instant. A cell delivers it later, as a real camera does."""

    stamp_s: float  # sim time of the trigger (s)
    wrist: CameraFrame | None
    overhead: CameraFrame | None
    markers_m: np.ndarray | None = None  # truth: the joint network's labels, (fingers, markers, 3) (m)


@dataclass(frozen=True)
class HeadReading:
    """What a rigid head's own sensors report on one tick (with their noise and resolution)."""

    effort_n: float = 0.0  # jaw drive force from the motor current (N); 0 for the jamming bed
    opening_m: float = 0.0  # span between the jaws from their encoders (m); 0 for the jamming bed
    speed_m_s: float = 0.0  # jaws' closing speed (m/s)
    wrist_force_n: float = 0.0  # wrist force-torque sensor: push up on the head, tared (N); the load hanging on
    # the head reads negative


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
    """One jerk-limited joint setpoint for the arm (rad, rad/s, rad/s^2)."""

    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray | None = None  # the setpoint's acceleration: the servo follows the move's curve between ticks


@dataclass(frozen=True)
class Command:
    """What a controller sends to the cell on one control tick."""

    arm: ArmSetpoint | None  # None holds the last setpoint
    grip: float  # the gripper's actuator setpoint in its own unit (see `Actuator`): Pa or N


class Approach(enum.Enum):
    """How a gripper takes an object."""

    SIDE = "side"  # fingers close on the object's sides at a height planned from the depth image (origami)
    TOP = "top"  # the head goes down onto the object from above, on a planned rectangle (jamming bed, jaws)


class Actuator(enum.Enum):
    """What a gripper's grip command drives, and its unit."""

    PRESSURE = "pressure"  # inflation of the finger pouches (Pa)
    VACUUM = "vacuum"  # vacuum in the jamming membrane, below ambient (Pa)
    JAW_FORCE = "jaw force"  # drive force of each jaw, a current-limited motor (N)


@dataclass(frozen=True)
class FingerChain:
    """The fingers' kinematics by design (not measured): forward kinematics from joint angles to markers.

    Finger f is a serial chain of revolute joints. Its joint 0 frame sits at `base[f]` in the palm frame;
    joint n turns link n about `axes[f][n]` (a unit vector in link n's frame, which at zero angle coincides
    with its parent's frame); joint n + 1, or for the last link the tip, sits `link_lengths_m[f][n]` along
    link n's +z. Marker m of finger f is at `markers[f][m]` = (link index, offset in that link's frame (m)),
    in the order of the joint network's keypoints (finger-major). The TCP sits at `tcp_m` in the palm frame.
    """

    base: tuple[Pose, ...]  # joint 0 of each finger in the palm frame (m, quaternion x, y, z, w)
    axes: tuple[tuple[tuple[float, float, float], ...], ...]  # each joint's rotation axis in its link's frame
    link_lengths_m: tuple[tuple[float, ...], ...]  # each link, from its joint to the next joint along +z (m)
    markers: tuple[tuple[tuple[int, tuple[float, float, float]], ...], ...]  # per finger: (link, offset (m))
    tcp_m: tuple[float, float, float] = (0.0, 0.0, 0.0)  # the tool centre point in the palm frame (m)


@dataclass(frozen=True)
class JointSpring:
    """The pseudo-rigid-body model's torsional spring at every finger joint, by design (seed 000, sec. II-B):

        tau = k(P, d) * d - c * omega,   k(P, d) = k0 * (1 + kp * P / P_max) * (1 + k_theta * d^2),   d = phi(P) - theta

    d clipped to +-max_deflection_rad, where the law saturates. A positive torque turns the joint towards phi."""

    k0_nm_per_rad: float  # stiffness at P = 0 and no deflection (N m / rad)
    kp: float  # relative stiffening at P_max
    k_theta: float  # hardening with deflection (1 / rad^2)
    max_deflection_rad: float  # the deflection at which the law saturates (rad)
    pressure_max_pa: float  # P_max (Pa)
    damping_nms: float = 0.0  # viscous damping c of each joint (N m s / rad): a moving joint's spring also pushes c * omega

    def torque(self, pressure_pa: float, deflection_rad: np.ndarray) -> np.ndarray:
        """The spring torque (N m) of joints deflected by d = phi(P) - theta (rad), at pressure P (Pa)."""
        d = np.clip(deflection_rad, -self.max_deflection_rad, self.max_deflection_rad)
        return self._scale(pressure_pa) * (1.0 + self.k_theta * d * d) * d

    def slope(self, pressure_pa: float, deflection_rad: np.ndarray) -> np.ndarray:
        """d tau / d d (N m / rad) at a deflection (rad); 0 where the law saturates."""
        d = np.asarray(deflection_rad, float)
        inside = np.abs(d) < self.max_deflection_rad
        return np.where(inside, self._scale(pressure_pa) * (1.0 + 3.0 * self.k_theta * d * d), 0.0)

    def _scale(self, pressure_pa: float) -> float:
        return self.k0_nm_per_rad * (1.0 + self.kp * float(np.clip(pressure_pa / self.pressure_max_pa, 0.0, 1.0)))


ACTUATOR_UNITS: dict[Actuator, tuple[str, float]] = {  # how each actuator is shown: unit, scale from SI
    Actuator.PRESSURE: ("kPa", 1e-3), Actuator.VACUUM: ("kPa", 1e-3), Actuator.JAW_FORCE: ("N", 1.0)}


def actuator_measured(obs: Observation, actuator: Actuator) -> float:
    """The mounted actuator's own sensor reading, in its unit: the pressure sensor, or the jaws' drive force."""
    if actuator is Actuator.JAW_FORCE:
        return obs.head.effort_n if obs.head is not None else 0.0
    return obs.pressure_measured_pa


@dataclass(frozen=True)
class PinBed:
    """A pin bed's layout: what the planner needs to predict its press from a depth image."""

    pins: int  # pins per row and per column, on a square grid centred on the tool axis
    pitch_m: float  # pin spacing (m)
    tip_radius_m: float  # the round tip's radius (m)
    push_n: float  # what one pin that meets a surface adds to the wrist sensor's reading (N): its spring and its weight


@dataclass(frozen=True)
class GripperSpec:
    """What a controller may know about the mounted gripper."""

    name: str
    pressure_max_pa: float  # the actuator's limit in its unit (see `actuator`): Pa of pressure or vacuum, N of jaw force
    fingers: int
    joints_per_finger: int
    opening_m: float  # free span between fingertips at zero pressure, or between the open jaws, or the bed's width (m)
    rest_pa: tuple[float, ...] = ()  # pressures (Pa) at which the free rest angles are tabulated
    rest_rad: tuple[tuple[float, ...], ...] = ()  # free rest angle phi(P) of every finger joint (flat) at each
    approach: Approach = Approach.SIDE
    actuator: Actuator = Actuator.PRESSURE
    force_source: str = "origripnet"  # the force source its own sensors feed (registry name in perception.force): the
    # origami's is its wrist camera's
    force_floor_n: float = 0.0  # the lowest grip-force limit its force control can honour (N): a limit below this
    # rules the gripper out of the choice
    head_depth_m: float = 0.0  # a top-down head: from the tool frame down to its lowest point at rest (m)
    press_travel_m: float = 0.0  # the jamming bed: how far its pins can be pushed up (m)
    pin_bed: PinBed | None = None  # the jamming bed: its pins' layout and push; None for other heads
    head_mass_kg: float = 0.0  # a top-down head's mass below its wrist sensor (kg): what its inertia adds to the reading
    plate_m: tuple[float, float] = (0.0, 0.0)  # the jaws: a plate's thickness along the squeeze and width across it (m)
    marker_rgb: tuple[tuple[float, float, float], ...] = ()  # each joint marker's colour by design (RGB fractions), in
    # the order of the joint network's keypoints (finger-major); (): no coloured markers
    chain: FingerChain | None = None  # the fingers' kinematics by design, for joint angles from keypoints; None:
    # no markers to fit (a rigid head)
    spring: JointSpring | None = None  # the finger joints' spring law by design, for the grip force from the joints'
    # deflection; None: a rigid head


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


@dataclass(frozen=True)
class GraspPlan:
    """Where and how one gripper takes the object, planned on the overhead frame (world frame, m, rad)."""

    gripper: str  # registry name of the gripper that takes it
    x_m: float
    y_m: float
    yaw_rad: float  # the squeeze axis (side grasp, jaws) or the bed's yaw about world z (rad)
    grasp_z_m: float  # tool-frame height at the grasp: the side grasp's height, a head's lowest descent (m)
    top_z_m: float  # the highest surface under the gripper (m)
    width_m: float  # the object's width along the squeeze axis (m); 0 for the bed
    confidence: float  # P(success) the planner gave it
    press_n: float = 0.0  # the bed: what its wrist sensor will read at the press's lowest height (N), from the
    # depth image; 0 for other heads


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
