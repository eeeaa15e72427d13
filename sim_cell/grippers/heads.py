"""The rigid top-down heads on the arm: the jamming bed and the parallel jaws, each behind the `Gripper` interface.

Both hang under the arm's tool flange by constraints (the bed is nine multibodies), on a palm
plate with a `tcp` frame at its lower face; the head frame is z up, so it is flipped onto the
palm's z-down tcp. Each reports what a real one would: the jaws their drive's current (as force),
their encoders and speed; the bed its vacuum sensor and a wrist force-torque sensor.
"""

from __future__ import annotations

import dataclasses
from abc import abstractmethod
from typing import Any

import numpy as np

from sim_cell.arm import mount_xml
from sim_cell.grippers.base import Gripper
from sim_cell.grippers.jamming import JammingDesign, JammingHead
from sim_cell.grippers.parallel import ParallelJawDesign, ParallelJawHead
from sim_cell.interface import Actuator, Approach, GripperSpec, HeadReading, PinBed, Pose, VisualShape
from sim_cell.load_cell import squeeze_force

FLIP = (1.0, 0.0, 0.0, 0.0)  # the head frame is z up; the palm's tcp z points down
HEAD_RGBA = (0.3, 0.35, 0.55, 1.0)


class TopHead(Gripper):
    """A rigid head mounted by constraints: no finger chain in the robot's URDF."""

    def urdf(self, parent_link: str) -> str:  # noqa: ARG002 - the mount hangs on the arm's flange
        return mount_xml()

    def finger_joint_names(self) -> list[list[str]]:
        return []

    def rest_angles(self, pressure_pa: float) -> np.ndarray:  # noqa: ARG002
        return np.zeros((0, 0))

    def joint_torques(self, pressure_pa: float, q: np.ndarray, qd: np.ndarray) -> np.ndarray:  # noqa: ARG002
        return np.zeros((0, 0))

    def marker_colors(self) -> np.ndarray:
        return np.zeros((0, 0, 3))

    ft_noise_n: float  # the wrist force-torque sensor's noise (N)
    _tare_n: float = 0.0
    _rng: np.random.Generator

    @abstractmethod
    def _mount_force_n(self) -> float:
        """The vertical force the head's mount carries (N, world z): what a wrist force-torque sensor reads."""

    def tare(self) -> None:
        """Zero the wrist sensor on the head hanging free (its own weight is not a press)."""
        self._tare_n = self._mount_force_n() if self.head is not None else 0.0

    def _wrist_force_n(self) -> float:
        """The wrist sensor's reading (N): the mount's force less the tare, with the sensor's noise."""
        return self._mount_force_n() - self._tare_n + float(self._rng.normal(0.0, self.ft_noise_n))

    @abstractmethod
    def half_extents_m(self) -> tuple[float, float, float]:
        """Half the head's size in its frame (m), hanging below the tool frame: for viewers."""

    def visuals(self) -> list[VisualShape]:
        """The head as one box under the tool frame (its z points down, into the head)."""
        half = self.half_extents_m()
        return [VisualShape("gripper/tcp", "box", tuple(2 * v for v in half), None, HEAD_RGBA,
                            Pose((0.0, 0.0, half[2]), (0.0, 0.0, 0.0, 1.0)))]


class JammingGripper(TopHead):
    """The 9 x 9 pin bed: presses onto the object, then jams under a measured vacuum."""

    def __init__(self, design: JammingDesign | None = None, vacuum_pa: float | None = None, vacuum_tau_s: float = 0.08,
                 ft_noise_n: float = 0.02, vacuum_noise_pa: float = 30.0) -> None:
        # a wrist sensor of a Nano17's class, and a gauge resolving 2 % of the seal vacuum
        self.design = dataclasses.replace(design or JammingDesign(), ft_noise_n=ft_noise_n, vacuum_noise_pa=vacuum_noise_pa)
        self.vacuum_pa = vacuum_pa  # the vacuum a full command asks for (Pa); None: the design's seal vacuum
        self.vacuum_tau_s = vacuum_tau_s  # the pump's lag (s)
        self.ft_noise_n = ft_noise_n  # wrist force-torque sensor noise (N)
        self.eject_push_n = 1.0  # each pin's push on release, the puff (N): the springs alone (0.3 N) let the object
        # come up with the bed, wedged between pins
        self.eject_s = 0.2  # the puff lasts this long (s), then the springs alone: a bed still puffing as it rose left
        # the table with 33 N of pins' push gone in one step, and jolted the arm to 57 rad/s^3
        self._puff_left_s = 0.0
        self.head: JammingHead | None = None
        self._tare_n = 0.0
        self._command = 0.0

    @property
    def spec(self) -> GripperSpec:
        d = self.design
        full = self.vacuum_pa if self.vacuum_pa is not None else d.seal_vacuum_pa
        # its squeeze is the membrane's, not regulated: some 36 N with every pin on the object (81 x 0.45 N), so it
        # honours only limits above that, with the press on top
        return GripperSpec(name="jamming", pressure_max_pa=full, fingers=0, joints_per_finger=0, opening_m=d.head_width_m,
                           approach=Approach.TOP, actuator=Actuator.VACUUM, force_source="wrist-ft",
                           force_floor_n=40.0, head_depth_m=d.pin_span_m,
                           press_travel_m=d.travel_m, head_mass_kg=d.mass_kg,
                           pin_bed=PinBed(d.pins, d.pitch_m, d.pin_radius_m, d.pin_push_n))

    def mount(self, pb: Any, client: int, robot: int, tcp_link: int, rng: np.random.Generator) -> None:
        self._rng = rng
        self.head = JammingHead(self.design, pb, client, rng=rng)
        self.head.build(((0.0, 0.0, 0.0), FLIP), robot, tcp_link)
        self.head.soften()
        self._command = 0.0

    def _mount_force_n(self) -> float:
        """The vertical force the head's mount carries (N, world z): a wrist force-torque sensor between the flange
        and the bed reads what the bed passes on to the arm: its weight, what it presses on, what hangs on it by
        any means (squeeze, friction, suction) and its inertia."""
        pb, c = self.head._pb, self.head._c
        return float(sum(pb.getConstraintState(cid, physicsClientId=c)[2] for cid in self.head.constraints))

    def command(self, grip: float) -> None:
        """grip: the vacuum setpoint (Pa below ambient), never above the bed's full vacuum; zero softens."""
        grip = float(np.clip(grip, 0.0, self.spec.pressure_max_pa))
        if grip > 0.0 and self._command <= 0.0:
            self.head.jam(grip, tau_s=self.vacuum_tau_s)
        elif grip <= 0.0 and self._command > 0.0:
            self.head.soften(push_n=self.eject_push_n)  # vent with a puff: the pins push the object out
            self._puff_left_s = self.eject_s
        self._command = grip

    def on_step(self, h: float, obj: int) -> None:
        if self._puff_left_s > 0.0:
            self._puff_left_s -= h
            if self._puff_left_s <= 0.0 and not self.head.jammed:
                self.head.soften()  # the puff is over: the springs alone
        self.head.apply_suction(obj, dt_s=h)

    def measured_pressure_pa(self) -> float:
        return self.head.read_vacuum_pa()

    def reading(self) -> HeadReading:
        return HeadReading(wrist_force_n=self._wrist_force_n())

    def true_force_n(self, pb: Any, client: int, obj: int) -> float:
        """The largest compression the bed puts on the object (N), as a load cell inside it would read: along each
        of the head's horizontal axes the smaller of the two sides' pushes, and the pins' push down on it (which
        the table, or its weight, answers)."""
        rows = set(self.head.rows)
        pushes = [np.array(c[7]) * c[9] for c in pb.getContactPoints(bodyA=obj, physicsClientId=client) if c[2] in rows]
        if not pushes:
            return 0.0
        force = np.array(pushes)  # each contact's push on the object (world), (n, 3)
        orn = pb.getBasePositionAndOrientation(self.head.rows[0], physicsClientId=client)[1]
        axes = np.array(pb.getMatrixFromQuaternion(orn)).reshape(3, 3).T  # rows: the head's x, y, z in the world
        along = force @ axes.T  # (n, 3) in the head's frame
        squeeze = [min(along[:, k][along[:, k] > 0].sum(), -along[:, k][along[:, k] < 0].sum()) for k in (0, 1)]
        down = -along[:, 2][along[:, 2] < 0].sum()  # the head's z points up: pins pushing the object down
        return float(max(*squeeze, down))

    def bodies(self) -> list[int]:
        return list(self.head.rows) if self.head is not None else []

    def half_extents_m(self) -> tuple[float, float, float]:
        d = self.design
        return (d.head_width_m / 2, d.head_width_m / 2, d.pin_span_m / 2)


class ParallelGripper(TopHead):
    """Two plates on prismatic joints, a current-limited drive: the grip command is the drive force (N)."""

    def __init__(self, design: ParallelJawDesign | None = None, ft_noise_n: float = 0.02) -> None:
        self.design = design or ParallelJawDesign()
        self.head: ParallelJawHead | None = None
        self.ft_noise_n = ft_noise_n  # the wrist force-torque sensor's noise (N)
        self._tare_n = 0.0

    @property
    def spec(self) -> GripperSpec:
        d = self.design
        return GripperSpec(name="parallel", pressure_max_pa=d.grip_force_n, fingers=2, joints_per_finger=1,
                           opening_m=d.max_opening_m, approach=Approach.TOP, actuator=Actuator.JAW_FORCE,
                           force_source="jaw-effort", force_floor_n=1.0, head_depth_m=d.reach_m + 0.01,
                           plate_m=(d.jaw_size_m[0], d.jaw_size_m[1]))

    def mount(self, pb: Any, client: int, robot: int, tcp_link: int, rng: np.random.Generator) -> None:
        self._rng = rng
        self.head = ParallelJawHead(self.design, pb, client, rng=rng)
        self.head.build(((0.0, 0.0, 0.0), FLIP), robot, tcp_link)
        self.head.open()

    def _mount_force_n(self) -> float:
        """The vertical force the jaws' mount carries (N, world z): a wrist force-torque sensor's reading."""
        return float(self.head._pb.getConstraintState(self.head.constraint, physicsClientId=self.head._c)[2])

    def command(self, grip: float) -> None:
        """grip: each jaw's drive force (N); zero or less opens the jaws fully."""
        if grip > 0.0:
            self.head.command_force(min(grip, self.design.grip_force_n))
        elif self.head.closed:
            self.head.open()

    def on_step(self, h: float, obj: int) -> None:
        pass

    def measured_pressure_pa(self) -> float:
        return 0.0

    def reading(self) -> HeadReading:
        r = self.head.read()
        return HeadReading(effort_n=r.effort_n, opening_m=r.opening_m, speed_m_s=r.speed_m_s,
                           wrist_force_n=self._wrist_force_n())

    def true_force_n(self, pb: Any, client: int, obj: int) -> float:
        """The squeeze between the plates along the jaw axis (N), as a load cell in the object reads it."""
        contacts = pb.getContactPoints(bodyA=obj, bodyB=self.head.body, physicsClientId=client)
        if not contacts:
            return 0.0
        orn = pb.getBasePositionAndOrientation(self.head.body, physicsClientId=client)[1]
        axis = np.array(pb.getMatrixFromQuaternion(orn)).reshape(3, 3)[:, 0]  # jaw 0 closes along +x
        return squeeze_force(contacts, [{0}, {1}], axis)

    def bodies(self) -> list[int]:
        return [self.head.body] if self.head is not None else []

    def half_extents_m(self) -> tuple[float, float, float]:
        d = self.design
        thick, wide, _ = d.jaw_size_m
        return (d.max_opening_m / 2 + thick, wide / 2, d.reach_m / 2)

