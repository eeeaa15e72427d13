"""The grasp-trial cell: one object in a random pose, the overhead RGB-D camera, and a free gripper head.

Labels and the planner's evaluation need thousands of top-down grasps (approach, press or close,
lift, hold). The arm adds nothing to a vertical grasp but IK and cost, so here the gripper head
hangs on a constraint that moves it like the arm's flange would: the same head models, the same
contact physics, the same solver settings as `SimCell`.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field

import numpy as np

from sim_cell import cameras
from sim_cell._pybullet import GRAVITY_M_S2, BoundClient, pb
from sim_cell.cameras import CameraConfig
from sim_cell.grippers.jamming import JammingDesign, JammingHead
from sim_cell.grippers.parallel import ParallelJawDesign, ParallelJawHead
from sim_cell.interface import CameraFrame, TopGrasp
from sim_cell.objects import resolve_object

TABLE_RGBA = (0.93, 0.93, 0.93, 1.0)


@dataclass(frozen=True)
class TrialOutcome:
    """What one grasp trial did."""

    lifted: bool  # the object left the table with the head
    held: bool  # still held at the end of the hold
    held_s: float  # how long it stayed held after the lift (s)
    press_n: float  # force the head pressed down with before gripping (N)
    contacts: int  # pins or jaws touching the object when the grip closed


@dataclass(frozen=True)
class TrialConfig:
    """One trial world."""

    object: str  # registry name or URDF path
    object_scale: float = 1.0  # global scale for URDF objects: random_urdfs at their own size, 4 to 16 cm,
    # mostly larger than the jamming head (7.65 cm) in some direction, as the seed's objects were
    seed: int = 0  # seeds the random pose
    random_tilt: bool = True  # drop from a random orientation (else upright with a random yaw)
    physics_hz: float = 240.0
    solver_iterations: int = 50  # as SimCell: fewer drop small cubes the pins do hold
    lift_m: float = 0.10  # (m)
    hold_s: float = 15.0  # the seed's Grasp-and-Hold time (s)
    camera: CameraConfig = field(default_factory=lambda: CameraConfig(width=128, height=128, fov_deg=32.0,
                                                                        depth=True, near_m=0.3, far_m=1.0))
    camera_height_m: float = 0.62  # (m) above the table, looking straight down


@dataclass(frozen=True)
class RestPose:
    """Where a dropped object came to rest in the trial cell, about the cell's centre (the camera's axis)."""

    position: tuple[float, float, float]  # the base's position (m), the table's top at z = 0
    orientation: tuple[float, float, float, float]  # the base's orientation (x, y, z, w quaternion)
    joints: tuple[tuple[int, tuple, tuple], ...]  # every moving joint: index, position (rad or m), zero velocity


def dropped_rest(object_name: str, object_scale: float, seed: int) -> RestPose:
    """How the trial cell's drop at `seed` leaves the object: one random pose generator for the planner's labels,
    its evaluation and every cell that drops an object (`SimCell` places it so), so that their poses pair."""
    with GraspTrialCell(TrialConfig(object=object_name, object_scale=object_scale, seed=seed)) as cell:
        return cell.rest


class GraspTrialCell:
    """The trial world. Use as a context manager; every trial starts from the same settled object."""

    def __init__(self, config: TrialConfig) -> None:
        self.config = config
        self._odef = resolve_object(config.object, config.object_scale)
        self._c = pb.connect(pb.DIRECT)
        self._rng = np.random.default_rng(config.seed)
        c = self._c
        pb.setGravity(0, 0, -GRAVITY_M_S2, physicsClientId=c)
        pb.setTimeStep(1.0 / config.physics_hz, physicsClientId=c)
        pb.setPhysicsEngineParameter(numSolverIterations=config.solver_iterations, physicsClientId=c)
        half = (0.4, 0.4, 0.02)
        col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half, physicsClientId=c)
        vis = pb.createVisualShape(pb.GEOM_BOX, halfExtents=half, rgbaColor=TABLE_RGBA, physicsClientId=c)
        self._table = pb.createMultiBody(0, col, vis, basePosition=(0, 0, -half[2]), physicsClientId=c)
        pb.changeDynamics(self._table, -1, lateralFriction=0.6, physicsClientId=c)
        self.object = self._odef.build(BoundClient(c))
        for link in range(-1, pb.getNumJoints(self.object, physicsClientId=c)):  # as SimCell: anchored friction
            if self._odef.friction is not None:
                pb.changeDynamics(self.object, link, lateralFriction=self._odef.friction, physicsClientId=c)
            pb.changeDynamics(self.object, link, frictionAnchor=True, physicsClientId=c)
        self._settled = self._drop()

    def _drop(self) -> tuple[tuple, tuple]:
        """Drop the object in a random pose near the middle and let it come to rest.

        URDF objects fall from a random orientation; the cell's shapes lie as they are made, at a random yaw."""
        c, rng = self._c, self._rng
        tilt = self.config.random_tilt and not self._odef.category.startswith("shape")
        euler = rng.uniform(-np.pi, np.pi, 3) if tilt else (0.0, 0.0, rng.uniform(-np.pi, np.pi))
        orn = pb.getQuaternionFromEuler(tuple(euler))
        pb.resetBasePositionAndOrientation(self.object, (0, 0, 0.5), orn, physicsClientId=c)
        lo, _ = self.aabb()
        xy = rng.uniform(-0.02, 0.02, 2)
        pb.resetBasePositionAndOrientation(self.object, (*xy, 0.5 - lo[2] + 0.005), orn, physicsClientId=c)
        still = 0
        for _ in range(int(4.0 * self.config.physics_hz)):
            pb.stepSimulation(physicsClientId=c)
            v, w = pb.getBaseVelocity(self.object, physicsClientId=c)
            still = still + 1 if np.linalg.norm(v) < 2e-3 and np.linalg.norm(w) < 2e-2 else 0
            if still > 48:  # 0.2 s at rest
                break
        pos, orn = pb.getBasePositionAndOrientation(self.object, physicsClientId=c)
        if abs(pos[0]) > 0.12 or abs(pos[1]) > 0.12:  # rolled away: put it back in view, resting as it lies
            lo, _ = self.aabb()
            pos = (0.0, 0.0, pos[2])
            pb.resetBasePositionAndOrientation(self.object, pos, orn, physicsClientId=c)
        self._settled_joints = self._joint_states()
        return pos, orn

    @property
    def rest(self) -> RestPose:
        """The settled pose every trial starts from."""
        pos, orn = self._settled
        return RestPose(tuple(float(v) for v in pos), tuple(float(v) for v in orn), tuple(self._settled_joints))

    def _joint_states(self) -> list[tuple[int, tuple, tuple]]:
        """Every moving joint's index, position (rad or m; a quaternion for a ball joint) and a zero velocity:
        an articulated object's links (the cable, the tongs' legs) rest where they settled, not where the
        last trial left them. Fixed joints have no state."""
        c, states = self._c, []
        for j in range(pb.getNumJoints(self.object, physicsClientId=c)):
            if pb.getJointInfo(self.object, j, physicsClientId=c)[3] < 0:  # fixed: no position index
                continue
            q, qd = pb.getJointStateMultiDof(self.object, j, physicsClientId=c)[:2]
            states.append((j, tuple(q), (0.0,) * len(qd)))
        return states

    def aabb(self) -> tuple[np.ndarray, np.ndarray]:
        """The object's world bounding box (m) over all its links."""
        c = self._c
        lo, hi = (np.array(v) for v in pb.getAABB(self.object, -1, physicsClientId=c))
        for j in range(pb.getNumJoints(self.object, physicsClientId=c)):
            a, b = (np.array(v) for v in pb.getAABB(self.object, j, physicsClientId=c))
            lo, hi = np.minimum(lo, a), np.maximum(hi, b)
        return lo, hi

    def _restore(self) -> None:
        """Put the object back as it settled, at rest: its base pose and every joint, all velocities zero."""
        c = self._c
        pb.resetBasePositionAndOrientation(self.object, *self._settled, physicsClientId=c)
        pb.resetBaseVelocity(self.object, (0, 0, 0), (0, 0, 0), physicsClientId=c)
        for j, q, qd in self._settled_joints:
            pb.resetJointStateMultiDof(self.object, j, targetValue=list(q), targetVelocity=list(qd), physicsClientId=c)

    # ----- camera --------------------------------------------------------------------------
    def overhead(self, with_mask: bool = False) -> tuple[CameraFrame, np.ndarray | None]:
        """The overhead RGB-D frame of the resting object, and (for labels only) its true pixel mask."""
        self._restore()
        frame = self._render_overhead(0.0)
        mask = None
        if with_mask:
            mask = cameras.segmentation(pb, self._c, self.config.camera, *self._overhead_view()) == self.object
        return frame, mask

    def _overhead_view(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Eye, target and up of the overhead camera: straight down from camera_height_m, image top towards -x."""
        return np.array([0.0, 0.0, self.config.camera_height_m]), np.zeros(3), np.array([-1.0, 0.0, 0.0])

    def _render_overhead(self, stamp_s: float) -> CameraFrame:
        """The overhead RGB-D frame."""
        return cameras.render(pb, self._c, self.config.camera, *self._overhead_view(), stamp_s)

    # ----- trials --------------------------------------------------------------------------
    def try_grasp(self, gripper: str, grasp: TopGrasp, hold_s: float | None = None) -> TrialOutcome:
        """Run one top-down grasp with a fresh head: approach, press or close, lift, hold."""
        self._restore()
        head = HEADS[gripper](self._c)
        try:
            return head.run(self, grasp, self.config.hold_s if hold_s is None else hold_s)
        finally:
            head.remove()

    def step(self, head: TrialHead) -> None:
        """One physics step with the head's own per-step actuation."""
        head.on_step(self.object)
        pb.stepSimulation(physicsClientId=self._c)

    def object_z(self) -> float:
        """The object's base height (m)."""
        return float(pb.getBasePositionAndOrientation(self.object, physicsClientId=self._c)[0][2])

    def lifted(self) -> bool:
        """The object is up: its base (a chain's first link: the charger's plug, the tongs' hinge) rose by
        half the lift. A cable may hang down to the table; a charger lifted by its cable far from the plug
        leaves the plug lying, which is not a grasp."""
        return self.object_z() > self.settled_z + 0.5 * self.config.lift_m

    @property
    def settled_z(self) -> float:
        return float(self._settled[0][2])

    def close(self) -> None:
        if self._c is not None:
            pb.disconnect(physicsClientId=self._c)
            self._c = None

    def __enter__(self) -> GraspTrialCell:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _yaw(yaw: float) -> tuple:
    return tuple(pb.getQuaternionFromEuler((0.0, 0.0, yaw)))


class TrialHead(ABC):
    """A head in a trial: how far down it goes, how it grips, what it does every step.

    `head` is the gripper model (a JammingHead or a ParallelJawHead): it builds, moves and removes itself."""

    head: JammingHead | ParallelJawHead

    @abstractmethod
    def bottom_z(self, grasp: TopGrasp) -> float:
        """Head-frame height (m) at the bottom of the approach."""

    @abstractmethod
    def grip(self) -> None:
        """Jam the bed or close the jaws."""

    @abstractmethod
    def release(self) -> None:
        """Let go: vent the bed or open the jaws."""

    @abstractmethod
    def contacts(self, obj: int) -> int:
        """How many pins or jaws touch the object."""

    @property
    @abstractmethod
    def half_extents_m(self) -> tuple[float, float, float]:
        """Half the head's size (m) in its frame, hanging below the frame's origin (for drawing it)."""

    def build(self, pose: tuple[tuple, tuple], grasp: TopGrasp) -> None:
        """A free head at `pose` in the world, ready for `grasp`."""
        self.head.build(pose)
        self.prepare(grasp)

    def mount(self, robot: int, link: int, pose: tuple[tuple, tuple]) -> None:
        """Fix the head on a robot link at `pose` in that link's frame (the arm-mounted cell)."""
        self.head.build(pose, robot, link)

    def move_to(self, pose: tuple[tuple, tuple]) -> None:
        self.head.move_to(pose)

    def remove(self) -> None:
        self.head.remove()

    def prepare(self, grasp: TopGrasp) -> None:  # noqa: B027 - optional: the bed needs no preparation
        """Ready the head for a grasp before it goes down (open the jaws to the planned span)."""

    def press_n(self) -> float:
        return 0.0

    def on_step(self, obj: int) -> None:  # noqa: B027 - optional: only the bed sucks
        """Per-step actuation (suction); nothing by default."""

    grip_s = 0.5  # time the grip takes to close or jam (s)

    def run(self, cell: GraspTrialCell, grasp: TopGrasp, hold_s: float) -> TrialOutcome:
        """Approach from 5 cm above, go down at 10 cm/s, grip, lift at 10 cm/s, hold."""
        hz, orn = cell.config.physics_hz, _yaw(grasp.yaw_rad)
        z_low = self.bottom_z(grasp)
        z = z_low + 0.05
        xy = (grasp.x_m, grasp.y_m)
        self.build(((*xy, z), orn), grasp)
        for _ in range(int(0.1 * hz)):
            cell.step(self)
        z = self._travel(cell, xy, orn, z, z_low)
        for _ in range(int(0.2 * hz)):
            cell.step(self)
        press, contacts = self.press_n(), self.contacts(cell.object)
        self.grip()
        for _ in range(int(self.grip_s * hz)):
            cell.step(self)
        self._travel(cell, xy, orn, z, z + cell.config.lift_m)
        lifted = cell.lifted()
        held_s = 0.0
        if lifted:
            for step in range(int(hold_s * hz)):
                cell.step(self)
                if step % 24 == 0 and not cell.lifted():
                    break
                held_s = (step + 1) / hz
        held = lifted and cell.lifted()
        return TrialOutcome(lifted, held, held_s, press, contacts)

    def _travel(self, cell: GraspTrialCell, xy: tuple, orn: tuple, z0: float, z1: float) -> float:
        steps = max(1, int(abs(z1 - z0) / 0.1 * cell.config.physics_hz))
        for i in range(steps):
            self.move_to(((*xy, z0 + (z1 - z0) * (i + 1) / steps), orn))
            cell.step(self)
        return z1


class JammingTrialHead(TrialHead):
    """The pin bed: presses until its pins reach the table beside the object (or their travel ends), then jams."""

    grip_s = 0.3

    def __init__(self, client: int, design: JammingDesign | None = None) -> None:
        self.head = JammingHead(design or JammingDesign(), pb, client)

    press_m = 0.006  # how far the table pushes the pins beside the object (m): every pin then presses

    def bottom_z(self, grasp: TopGrasp) -> float:
        d = self.head.design
        return max(d.pin_span_m - self.press_m, grasp.top_z_m - d.travel_m + d.pin_span_m + 0.002)

    def grip(self) -> None:
        self.head.jam()

    def contacts(self, obj: int) -> int:
        return self.head.contact_pins(obj)

    @property
    def half_extents_m(self) -> tuple[float, float, float]:
        d = self.head.design
        return (d.head_width_m / 2, d.head_width_m / 2, d.pin_span_m / 2)

    def press_n(self) -> float:
        return self.head.press_force_n()

    def on_step(self, obj: int) -> None:
        self.head.apply_suction(obj)

    def release(self) -> None:
        self.head.soften()


class ParallelTrialHead(TrialHead):
    """The two-jaw gripper: opens to the planned span, goes down beside the object, closes under its force limit."""

    grip_s = 0.9
    floor_clearance_m = 0.0015  # the plates' lower edge stays this far above the table (m): a 6 mm plate is
    # gripped over 4.5 mm of its edge

    def __init__(self, client: int, design: ParallelJawDesign | None = None) -> None:
        self.head = ParallelJawHead(design or ParallelJawDesign(), pb, client)

    def bottom_z(self, grasp: TopGrasp) -> float:
        d = self.head.design
        edge = max(self.floor_clearance_m, grasp.top_z_m - 0.8 * d.jaw_size_m[2])  # the plates' lower edge
        return edge + d.reach_m + 0.01

    def prepare(self, grasp: TopGrasp) -> None:
        self.head.open(grasp.opening_m + 0.01 if grasp.opening_m > 0 else None)

    def release(self) -> None:
        self.head.open()

    def grip(self) -> None:
        self.head.close()

    def contacts(self, obj: int) -> int:
        return len(self.head.contact_links(obj))

    @property
    def half_extents_m(self) -> tuple[float, float, float]:
        d = self.head.design
        thick, wide, _ = d.jaw_size_m
        return (d.max_opening_m / 2 + thick, wide / 2, d.reach_m / 2)


HEADS: dict[str, type[TrialHead]] = {"jamming": JammingTrialHead, "parallel": ParallelTrialHead}
