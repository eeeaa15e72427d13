"""The simulated cell: PyBullet world, arm, gripper, cameras, load cell and one object."""

from __future__ import annotations

import dataclasses
import shutil
from dataclasses import dataclass, field

import numpy as np

from sim_cell import cameras
from sim_cell._pybullet import GRAVITY_M_S2, BoundClient, pb
from sim_cell.arm import ARM_DOF, ArmKinematics, drive_arm, joint_indices, link_indices, temp_dir, write_robot_urdf
from sim_cell.bounds import Angle, Force, Fraction, Hertz, LengthOrZero, Mass, Scale, Seed, Workspace
from sim_cell.cameras import CameraConfig
from sim_cell.disturbance import PullConfig
from sim_cell.errors import ObjectDataError, SceneError
from sim_cell.faults import FaultConfig, FaultInjector
from sim_cell.grasp_trial import dropped_rest
from sim_cell.grippers import make_gripper
from sim_cell.interface import Actuator, CameraFrame, Command, GripperSpec, ObjectSpec, Observation, Pose, Shot, VisualShape
from sim_cell.load_cell import squeeze_force
from sim_cell.objects import made_fragile, resolve_object
from sim_cell.realism import REAL_BREAK_SPREAD, REAL_SENSOR, SensorConfig, WristSensor, drawn_break_force, table_texture
from sim_cell.regulator import PressureRegulator, RegulatorConfig

BROKEN_RGBA = (0.35, 0.05, 0.05, 1.0)  # what a broken object looks like
BACKGROUNDS = {"white": (0.93, 0.93, 0.93, 1.0), "green": (0.15, 0.6, 0.25, 1.0), "black": (0.04, 0.04, 0.04, 1.0)}
URDF_FLAGS = pb.URDF_USE_INERTIA_FROM_FILE  # the padded finger inertias must be used as written
# Home: the gripper pointing down beside the overhead camera's view, where the planner's frame is taken. Above the
# pick area's edge (0.45, 0) the top heads hung in that view (the bed's pins filled 739 pixels the planner took for
# the object)
HOME_TCP = Pose((0.45, 0.20, 0.35), (1.0, 0.0, 0.0, 0.0))
TABLE_HALF_M = (0.8, 0.7, 0.02)  # the table's half sizes (m) ...
TABLE_CENTRE_M = (0.45, 0.0, -TABLE_HALF_M[2])  # ... and its centre: its top is z = 0 (m)
WRIST_EYE_PALM = np.array([0.0, -0.12, -0.05])  # wrist camera in the palm frame (m)
WRIST_TARGET_PALM = np.array([0.0, 0.0, 0.075])  # what it looks at: the fingers' middle (m)
OVERHEAD_CENTRE_XY = (0.55, 0.0)  # the overhead camera looks straight down on the pick area (m)
OVERHEAD_HEIGHT_M = 0.62  # ... from this high: the planner's training images were taken so (m)


@dataclass(frozen=True)
class CellConfig:
    """Everything that defines one simulated cell."""

    gripper: str = "origami3"  # registry name of the gripper
    object: str = "test-flat-20"  # registry name or URDF path
    object_xy_m: tuple[Workspace, Workspace] = (0.55, 0.0)  # where the fixture places the object (m)
    object_yaw_rad: Angle = 0.0  # its yaw about world z (rad)
    object_jitter_m: LengthOrZero = 0.005  # seeded random offset of the placement (m)
    object_scale: Scale = 1.0  # global scale for URDF objects
    object_drop: bool = False  # drop it from a seeded random orientation and let it come to rest, as the planner's
    # trial cell does at this seed (its labels and reports saw objects so; the drop's own 2 cm replace the jitter,
    # the yaw is the drop's); else it stands as its file defines it, at the yaw
    object_mass_kg: Mass | None = None  # overrides the object's mass (kg); None keeps its own
    break_force_n: Force | None = None  # makes the object fragile: it breaks above this true force (N)
    background: str = "white"  # table colour seen behind the fingers: white, green, black
    seed: Seed = 0  # seeds placement and sensor noise
    physics_hz: Hertz = 240.0  # physics steps per second of sim time
    control_hz: Hertz = 60.0  # control ticks per second of sim time
    wrist: CameraConfig = field(default_factory=CameraConfig)
    overhead: CameraConfig = field(default_factory=lambda: CameraConfig(
        width=128, height=128, rate_hz=5.0, fov_deg=32.0, depth=True, near_m=0.3, far_m=1.0))  # as the planner's
    regulator: RegulatorConfig = field(default_factory=RegulatorConfig)
    fault: FaultConfig | None = None  # a sensing fault to inject (see sim_cell/faults.py); None: a good day
    pull: PullConfig | None = None  # a pull on the held object that makes it slip (sim_cell/disturbance.py); None: none
    wrist_sensor: SensorConfig = field(default_factory=SensorConfig)  # the wrist camera's noise and exposure
    # (sim_cell/realism.py); the default: none
    table_texture: bool = False  # a seeded wood-like grain on the table around its colour, instead of a flat colour
    break_force_spread: Fraction = 0.0  # the object truly breaks at its declared force drawn within +- this share
    # (seeded); what the controller is told stays the declared one
    gui: bool = False  # open PyBullet's GUI instead of DIRECT

    def in_the_real_world(self) -> CellConfig:
        """This cell as the real world would give it (sim_cell/realism.py): the wrist camera's noise and exposure, a
        grained table, and break forces drawn around the declared ones."""
        return dataclasses.replace(self, wrist_sensor=REAL_SENSOR, table_texture=True,
                                   break_force_spread=REAL_BREAK_SPREAD)


@dataclass(frozen=True)
class BodyState:
    """One body as the cameras see it: its base pose and its movable joints' positions."""

    body: int  # PyBullet body id
    position: tuple[float, float, float]  # base position (m)
    orientation: tuple[float, float, float, float]  # base orientation (x, y, z, w)
    joints: tuple[int, ...]  # the movable joints' indices
    q: tuple[tuple[float, ...], ...]  # each one's position (rad or m; a spherical joint's quaternion)


@dataclass(frozen=True)
class SceneState:
    """A cell's visible state at one instant: enough for a cell of the same config to render what it saw."""

    stamp_s: float  # sim time (s)
    gripper: str  # the head on the flange
    broken: bool  # the object broke (it shows so)
    bodies: tuple[BodyState, ...]  # every body, by id


class SimCell:
    """A PyBullet cell behind the `Cell` protocol. Use as a context manager."""

    def __init__(self, config: CellConfig) -> None:
        background_rgba(config.background)  # fail before anything is built
        self.config = config
        self._gripper = make_gripper(config.gripper)
        self._object_def = made_fragile(resolve_object(config.object, config.object_scale), config.break_force_n)
        self.substeps = max(1, round(config.physics_hz / config.control_hz))
        self.control_dt_s = self.substeps / config.physics_hz
        self.arm_dof = ARM_DOF
        self._tmp = temp_dir()
        self._client = pb.connect(pb.GUI if config.gui else pb.DIRECT)
        self._urdf = write_robot_urdf(self._gripper, self._tmp)
        self.kinematics = ArmKinematics(pb, self._urdf, self._gripper.tcp_link, URDF_FLAGS)
        self._build()

    # ----- construction -------------------------------------------------------------------
    def _build(self) -> None:
        c = self._client
        pb.resetSimulation(physicsClientId=c)
        pb.setGravity(0, 0, -GRAVITY_M_S2, physicsClientId=c)
        pb.setTimeStep(1.0 / self.config.physics_hz, physicsClientId=c)
        pb.setPhysicsEngineParameter(numSolverIterations=50, physicsClientId=c)
        self._rng = np.random.default_rng(self.config.seed)
        self._movable: dict[int, tuple[int, ...]] = {}  # body -> its movable joints (`scene`)
        self._table = self._make_table()
        self._load_robot()
        fault = self.config.fault
        self.faults = FaultInjector(fault, np.random.default_rng(self.config.seed + 104729)) if fault else None
        sensor = self.config.wrist_sensor
        self._wrist_sensor = WristSensor(sensor, self.config.seed) if sensor.active else None
        self._object, self.object = self._place_object()
        stepper = self._object_def.stepper  # the object's own per-step hook (a deformable object's springs)
        self._object_stepper = stepper(BoundClient(self._client), self._object) if stepper is not None else None
        self._breaks_at_n = drawn_break_force(self.object.break_force_n, self.config.break_force_spread, self.config.seed)
        self._table_look: int | None = None
        self._draw_table_last()
        self._reset_state()

    def _load_robot(self) -> None:
        """The arm with the configured gripper on its flange (a head hung on it by constraints)."""
        c = self._client
        self._robot = pb.loadURDF(str(self._urdf), useFixedBase=True, flags=URDF_FLAGS, physicsClientId=c)
        self._links = link_indices(pb, self._robot, c)
        joints = joint_indices(pb, self._robot, c)
        self._arm_joints = list(range(ARM_DOF))
        self._finger_joints = [[joints[n] for n in finger] for finger in self._gripper.finger_joint_names()]
        self._finger_flat = [j for finger in self._finger_joints for j in finger]
        self._finger_links = [set(finger) for finger in self._finger_joints]
        self._tcp = self._links[self._gripper.tcp_link]
        self._palm = self._links[self._gripper.palm_link]
        self._frame_names = self._name_frames()
        self._arm_rgba = {v[1]: v[7] for v in pb.getVisualShapeData(self._robot, physicsClientId=c) if v[1] < ARM_DOF}
        self._arm_shown = set(self._arm_rgba)  # the arm's links drawn now (`_show_arm`)
        self._setup_fingers()
        self._home_robot()  # the head is hung on the flange where it will work from, not swung there
        self._gripper.mount(pb, c, self._robot, self._tcp, np.random.default_rng(self.config.seed + 31337))
        pressure_driven = self._gripper.spec.actuator is Actuator.PRESSURE
        self.regulator = PressureRegulator(self.config.regulator, self._gripper.spec.pressure_max_pa, self._rng) \
            if pressure_driven else None

    def change_gripper(self, name: str) -> None:
        """The tool changer: another registered gripper on the flange, the arm at home; the object stays as it lies."""
        if name == self.config.gripper:
            return
        gripper = make_gripper(name)  # KeyError names the known ones, before anything is taken apart
        for body in self._gripper.bodies():
            pb.removeBody(body, physicsClientId=self._client)
        pb.removeBody(self._robot, physicsClientId=self._client)
        self._movable.clear()  # body ids are handed out again
        self.kinematics.close()
        self.config = dataclasses.replace(self.config, gripper=name)
        self._gripper = gripper
        self._urdf = write_robot_urdf(self._gripper, self._tmp)
        self.kinematics = ArmKinematics(pb, self._urdf, self._gripper.tcp_link, URDF_FLAGS)
        self._load_robot()
        self._draw_table_last()
        self._home_robot()
        for _ in range(int(0.1 * self.config.physics_hz)):  # let a constrained head settle on the flange
            self._physics_step()
        self._gripper.tare()

    def _make_table(self) -> int:
        """The table's collision body, first in the world; what the cameras see of it is `_draw_table_last`'s."""
        c = self._client
        col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=TABLE_HALF_M, physicsClientId=c)
        unseen = pb.createVisualShape(pb.GEOM_BOX, halfExtents=TABLE_HALF_M, rgbaColor=(1, 1, 1, 0), physicsClientId=c)
        # a body without a visual is drawn as its collision shape, textured: an invisible one instead
        body = pb.createMultiBody(0, col, unseen, basePosition=TABLE_CENTRE_M, physicsClientId=c)
        pb.changeDynamics(body, -1, lateralFriction=0.6, physicsClientId=c)
        return body

    def _draw_table_last(self) -> None:
        """The table's look, a body without collision made after every other (again after a tool change).

        TinyRenderer draws bodies in the order they were made and shades each pixel a triangle covers that passes
        the depth test: drawn first, the table filling the frame is shaded under the fingers and the object too,
        drawn last only where it shows (measured: the wrist frame 12 to 15 % faster, every frame of a run the same,
        pixel for pixel)."""
        c = self._client
        if self._table_look is not None:
            pb.removeBody(self._table_look, physicsClientId=c)
        vis = pb.createVisualShape(pb.GEOM_BOX, halfExtents=TABLE_HALF_M, rgbaColor=background_rgba(self.config.background),
                                   physicsClientId=c)
        self._table_look = pb.createMultiBody(0, -1, vis, basePosition=TABLE_CENTRE_M, physicsClientId=c)
        if self.config.table_texture:
            path = table_texture(background_rgba(self.config.background), self.config.seed, self._tmp)
            pb.changeVisualShape(self._table_look, -1, rgbaColor=(1, 1, 1, 1), physicsClientId=c,
                                 textureUniqueId=pb.loadTexture(str(path), physicsClientId=c))

    def _setup_fingers(self) -> None:
        c, g = self._client, self._gripper
        if not self._finger_flat:
            return
        # Free the finger joints from PyBullet's default velocity motors: they are torque driven.
        pb.setJointMotorControlArray(
            self._robot, self._finger_flat, pb.VELOCITY_CONTROL, forces=[0.0] * len(self._finger_flat),
            physicsClientId=c,
        )
        for j in self._finger_flat:
            pb.changeDynamics(
                self._robot, j, linearDamping=0.0, angularDamping=0.0, jointDamping=0.0,
                lateralFriction=g.pad_friction, spinningFriction=g.pad_spin_friction_m, frictionAnchor=True,
                physicsClientId=c,
            )

    def _place_object(self) -> tuple[int, ObjectSpec]:
        c, cfg, odef = self._client, self.config, self._object_def
        try:
            body = odef.build(BoundClient(c))
        except pb.error as err:  # a URDF that passed the file checks but not PyBullet's loader
            raise ObjectDataError(f"{odef.name}: PyBullet cannot load this object ({err})") from None
        pb.resetBasePositionAndOrientation(body, (0, 0, 1.0), (0, 0, 0, 1), physicsClientId=c)
        lo, hi = (np.array(v) for v in pb.getAABB(body, -1, physicsClientId=c))
        for j in range(pb.getNumJoints(body, physicsClientId=c)):
            a, b = (np.array(v) for v in pb.getAABB(body, j, physicsClientId=c))
            lo, hi = np.minimum(lo, a), np.maximum(hi, b)
        centre_offset = (lo + hi) / 2 - np.array([0, 0, 1.0])
        half = (hi - lo) / 2
        xy = np.array(cfg.object_xy_m) + self._rng.uniform(-1, 1, 2) * cfg.object_jitter_m
        yaw = cfg.object_yaw_rad
        rot = np.array([[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]])
        base_xy = xy - rot @ centre_offset[:2]
        base_z = half[2] - centre_offset[2] + 0.001
        orn = pb.getQuaternionFromEuler((0, 0, yaw))
        pb.resetBasePositionAndOrientation(body, (*base_xy, base_z), orn, physicsClientId=c)
        links = range(-1, pb.getNumJoints(body, physicsClientId=c))
        for link in links:  # anchored friction on every object, as in the trial cell the planner was labelled in
            pb.changeDynamics(body, link, frictionAnchor=True, physicsClientId=c)
            if odef.friction is not None:
                pb.changeDynamics(body, link, lateralFriction=odef.friction, rollingFriction=odef.rolling_friction,
                                  physicsClientId=c)
        if cfg.object_mass_kg is not None:  # scale every link so that the whole body weighs what was asked
            masses = [pb.getDynamicsInfo(body, link, physicsClientId=c)[0] for link in links]
            total = sum(masses)
            for link, m in zip(links, masses):  # a massless file puts it all on the base
                share = m / total if total > 0 else float(link == -1)
                pb.changeDynamics(body, link, mass=share * cfg.object_mass_kg, physicsClientId=c)
        if cfg.object_drop:
            xy, half, orn = self._drop(body)
        spec = ObjectSpec(
            name=odef.name,
            half_extents_m=tuple(float(v) for v in half),
            start_pose=Pose((float(xy[0]), float(xy[1]), float(half[2] + 0.001)), tuple(orn)),
            grip_yaw_rad=float(yaw if odef.squeeze_along_x or half[0] <= half[1] else yaw + np.pi / 2),
            force_limit_n=odef.force_limit_n,
            break_force_n=odef.break_force_n,
        )
        return body, spec

    def _drop(self, body: int) -> tuple[np.ndarray, np.ndarray, tuple]:
        """The object at rest as the planner's grasp-trial cell drops it at this cell's seed (a seeded random
        orientation, within 2 cm of the centre), moved to the placement: the labels, the planner's evaluation and
        its earlier reports in that cell see the same poses. Returns the box centre's xy, half extents, orientation."""
        c, cfg = self._client, self.config
        rest = dropped_rest(cfg.object, cfg.object_scale, cfg.seed)
        x, y, z = rest.position
        pb.resetBasePositionAndOrientation(body, (x + cfg.object_xy_m[0], y + cfg.object_xy_m[1], z), rest.orientation,
                                           physicsClientId=c)
        for j, q, qd in rest.joints:
            pb.resetJointStateMultiDof(body, j, targetValue=list(q), targetVelocity=list(qd), physicsClientId=c)
        lo, hi = self._aabb(body)
        return (lo + hi)[:2] / 2, (hi - lo) / 2, rest.orientation

    def _aabb(self, body: int) -> tuple[np.ndarray, np.ndarray]:
        c = self._client
        lo, hi = (np.array(v) for v in pb.getAABB(body, -1, physicsClientId=c))
        for j in range(pb.getNumJoints(body, physicsClientId=c)):
            a, b = (np.array(v) for v in pb.getAABB(body, j, physicsClientId=c))
            lo, hi = np.minimum(lo, a), np.maximum(hi, b)
        return lo, hi

    def _reset_state(self) -> None:
        self._home_robot()
        self._sim_time = 0.0
        self._force_n = 0.0
        self.broken_at_s: float | None = None  # when the object broke (s); None: whole
        self.pulled_at_s: float | None = None  # when the configured pull began (s); None: not (yet)
        self.peak_finger_speed = 0.0
        for _ in range(int(0.25 * self.config.physics_hz)):  # let the object and a constrained head settle
            self._physics_step()
        self._gripper.tare()
        self._sim_time = 0.0

    def _home_robot(self) -> None:
        """The arm at home, the fingers at their rest angles, the arm's setpoint there."""
        q, _ = self.kinematics.solve(HOME_TCP, np.array([0.0, 0.5, 0.0, -1.4, 0.0, 1.2, 0.0]))
        for j, v in zip(self._arm_joints, q):
            pb.resetJointState(self._robot, j, v, physicsClientId=self._client)
        rest = self._gripper.rest_angles(0.0)
        for finger, angles in zip(self._finger_joints, rest):
            for j, v in zip(finger, angles):
                pb.resetJointState(self._robot, j, v, physicsClientId=self._client)
        self._arm_target = (q.copy(), np.zeros(ARM_DOF), np.zeros(ARM_DOF))
        self._since_command_s = 0.0  # time since the arm setpoint was set (s)
        self._apply_arm()

    # ----- the Cell protocol ---------------------------------------------------------------
    @property
    def broken(self) -> bool:
        """The object broke (ground truth)."""
        return self.broken_at_s is not None

    @property
    def gripper(self) -> GripperSpec:
        return self._gripper.spec

    @property
    def gripper_model(self):  # noqa: ANN201 - the simulated gripper, for sim-side tests only
        return self._gripper

    def reset(self) -> Observation:
        """Rebuild the world from the config (same seed: same world) and observe it."""
        self._build()
        return self.observe(wrist=True, overhead=True, frames=True)

    def act(self, command: Command) -> None:
        """Apply a command: the arm setpoint (if any) and the pressure setpoint."""
        if command.arm is not None:
            qdd = command.arm.qdd if command.arm.qdd is not None else np.zeros(ARM_DOF)
            self._arm_target = (np.asarray(command.arm.q, float), np.asarray(command.arm.qd, float), np.asarray(qdd, float))
            self._since_command_s = 0.0
        if self.regulator is not None:
            self.regulator.command(command.grip)
        else:
            self._gripper.command(command.grip)

    def step(self) -> None:
        """Advance physics by one control period."""
        force = 0.0
        for _ in range(self.substeps):
            force += self._physics_step()
        self._force_n = force / self.substeps
        # The break reads the load cell's value (the control period's mean): single-step contact
        # impulses of PyBullet's solver are not forces a material would feel.
        if self._breaks_at_n is not None and self._force_n > self._breaks_at_n and not self.broken:
            self._break()

    def observe(self, wrist: bool, overhead: bool, frames: bool = False, shot: Shot | None = None) -> Observation:
        """The cell's state now, with camera frames where asked for: rendered now, or those of `shot`, taken
        earlier and delivered now (the loop's cameras, `sim_cell/camera_stream.py`)."""
        c = self._client
        arm = pb.getJointStates(self._robot, self._arm_joints, physicsClientId=c)
        fq, fqd = self._finger_state()
        tcp = pb.getLinkState(self._robot, self._tcp, computeForwardKinematics=True, physicsClientId=c)
        obj_pos, obj_orn = pb.getBasePositionAndOrientation(self._object, physicsClientId=c)
        if shot is None:
            shot = self.shoot(wrist, overhead) if wrist or overhead else Shot(self._sim_time, None, None)
        obs = Observation(
            stamp_s=self._sim_time,
            arm_q=np.array([s[0] for s in arm]),
            arm_qd=np.array([s[1] for s in arm]),
            tcp_pose=Pose(tuple(tcp[4]), tuple(tcp[5])),
            finger_q=fq,
            finger_qd=fqd,
            pressure_measured_pa=self.regulator.measure() if self.regulator is not None else self._gripper.measured_pressure_pa(),
            wrist=shot.wrist if shot.wrist is None or self._wrist_sensor is None else self._wrist_sensor.apply(shot.wrist),
            overhead=shot.overhead,
            frames=self._frames() if frames else None,
            load_cell_force_n=self._force_n,
            object_pose=Pose(tuple(obj_pos), tuple(obj_orn)),
            markers_m=shot.markers_m,
            head=self._gripper.reading(),
        )
        return self.faults.apply(obs) if self.faults is not None else obs

    def shoot(self, wrist: bool, overhead: bool, labels: bool = True) -> Shot:
        """The cameras' frames of this instant, rendered now, with the markers' true positions beside the wrist's
        (labels: False leaves them out, for a mirror whose frames go back without them)."""
        shot = Shot(self._sim_time, self._render_wrist() if wrist else None,
                    self._render_overhead() if overhead else None, self.markers() if wrist and labels else None)
        if self.config.gui:  # the GUI draws what the cameras hid: the whole arm again for it
            self._show_arm(set(self._arm_rgba))
        return shot

    def scene(self) -> SceneState:
        """What the cameras would see now, as a state another cell of the same config can show (`show`)."""
        c = self._client
        bodies = []
        for i in range(pb.getNumBodies(physicsClientId=c)):
            body = pb.getBodyUniqueId(i, physicsClientId=c)
            pos, orn = pb.getBasePositionAndOrientation(body, physicsClientId=c)
            joints = self._movable_joints(body)
            q = tuple(tuple(s[0]) for s in pb.getJointStatesMultiDof(body, joints, physicsClientId=c)) if joints else ()
            bodies.append(BodyState(body, tuple(pos), tuple(orn), joints, q))
        return SceneState(self._sim_time, self.config.gripper, self.broken, tuple(bodies))

    def show(self, scene: SceneState) -> None:
        """Pose this cell as `scene` was taken, for its cameras only (no physics runs): the head of the scene on the
        flange, every body's base and joints where they were, the object broken if it was. SceneError when the
        bodies are not this cell's."""
        c = self._client
        self.change_gripper(scene.gripper)
        ids = tuple(pb.getBodyUniqueId(i, physicsClientId=c) for i in range(pb.getNumBodies(physicsClientId=c)))
        if ids != tuple(b.body for b in scene.bodies):
            raise SceneError(f"the scene's bodies {[b.body for b in scene.bodies]} are not this cell's {list(ids)}")
        for b in scene.bodies:
            pb.resetBasePositionAndOrientation(b.body, b.position, b.orientation, physicsClientId=c)
            if b.joints:
                pb.resetJointStatesMultiDof(b.body, list(b.joints), [list(q) for q in b.q], physicsClientId=c)
        if scene.broken and not self.broken:
            self._break()
        self._sim_time = scene.stamp_s

    def _movable_joints(self, body: int) -> tuple[int, ...]:
        """The joints of a body that move (fixed ones carry no state)."""
        if body not in self._movable:
            n = pb.getNumJoints(body, physicsClientId=self._client)
            self._movable[body] = tuple(j for j in range(n) if pb.getJointInfo(body, j, physicsClientId=self._client)[2]
                                        != pb.JOINT_FIXED)
        return self._movable[body]

    def inverse_kinematics(self, tcp_pose: Pose, seed_q: np.ndarray) -> np.ndarray:
        """Arm joint angles (rad) that reach tcp_pose; ValueError if out of reach (> 5 mm)."""
        q, err = self.kinematics.solve(tcp_pose, seed_q)
        if err > 0.005:
            raise ValueError(f"pose {tcp_pose.position} out of reach (IK error {err * 1000:.1f} mm)")
        return q

    def close(self) -> None:
        if self._client is not None:
            self.kinematics.close()
            pb.disconnect(physicsClientId=self._client)
            self._client = None
            shutil.rmtree(self._tmp, ignore_errors=True)

    def __enter__(self) -> SimCell:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def visual_shapes(self) -> list[VisualShape]:
        """Every visual of the robot, the object and the table, hung on its named frame."""
        c = self._client
        kinds = {pb.GEOM_MESH: "mesh", pb.GEOM_BOX: "box", pb.GEOM_SPHERE: "sphere", pb.GEOM_CYLINDER: "cylinder"}
        shapes = []
        for body, names in ((self._robot, self._frame_names), (self._object, {-1: "object"}),
                            (self._table_look, {-1: "table"})):
            for v in pb.getVisualShapeData(body, physicsClientId=c):
                link, geom, dims, mesh = v[1], v[2], v[3], v[4]
                if geom not in kinds or link not in names:
                    continue
                rgba = tuple(self._arm_rgba.get(link, v[7])) if body == self._robot else tuple(v[7])
                mesh_path = mesh.decode() if geom == pb.GEOM_MESH else None
                shapes.append(VisualShape(names[link], kinds[geom], tuple(dims), mesh_path, rgba, Pose(tuple(v[5]), tuple(v[6]))))
        return shapes + self._gripper.visuals()

    def _name_frames(self) -> dict[int, str]:
        """Link index -> frame name on the tree the recorder mirrors."""
        names = {-1: "arm/link0"}
        names.update({j: f"arm/link{j + 1}" for j in self._arm_joints})
        names[self._palm] = "gripper/palm"
        names[self._tcp] = "gripper/tcp"
        for f, finger in enumerate(self._finger_joints):
            names.update({j: f"gripper/finger{f}/joint{n}" for n, j in enumerate(finger)})
        return names

    def markers(self) -> np.ndarray | None:
        """World positions of the joint markers (fingers, markers, 3) (m): the joint network's labels."""
        points = self._gripper.marker_points()
        if not points:
            return None
        c = self._client
        out = np.zeros((len(points), len(points[0]), 3))
        for f, finger in enumerate(points):
            for m, (joint, offset) in enumerate(finger):
                link = self._finger_joints[f][joint]
                pos, orn = pb.getLinkState(self._robot, link, computeForwardKinematics=True, physicsClientId=c)[4:6]
                rot = np.array(pb.getMatrixFromQuaternion(orn, physicsClientId=c)).reshape(3, 3)
                out[f, m] = np.array(pos) + rot @ np.array(offset)
        return out

    def _frames(self) -> dict[str, Pose]:
        c = self._client
        frames = {}
        for link, name in self._frame_names.items():
            if link == -1:
                pos, orn = pb.getBasePositionAndOrientation(self._robot, physicsClientId=c)
            else:
                pos, orn = pb.getLinkState(self._robot, link, computeForwardKinematics=True, physicsClientId=c)[4:6]
            frames[name] = Pose(tuple(pos), tuple(orn))
        pos, orn = pb.getBasePositionAndOrientation(self._object, physicsClientId=c)
        frames["object"] = Pose(tuple(pos), tuple(orn))
        pos, orn = pb.getBasePositionAndOrientation(self._table, physicsClientId=c)
        frames["table"] = Pose(tuple(pos), tuple(orn))
        return frames

    def object_clearance_m(self) -> float:
        """Truth, for the judge: the height of the object's lowest point over the table (m), by its AABB (which
        PyBullet pads by about a millimetre)."""
        c = self._client
        return min(pb.getAABB(self._object, link, physicsClientId=c)[0][2]
                   for link in range(-1, pb.getNumJoints(self._object, physicsClientId=c)))

    def object_resting(self) -> bool:
        """Truth, for the judge: the object lies still with its lowest point on the table (within 5 mm)."""
        v, w = pb.getBaseVelocity(self._object, physicsClientId=self._client)
        on_table = self.object_clearance_m() < 0.005 + 0.001  # and the AABB's margin
        return on_table and float(np.linalg.norm(v)) < 0.02 and float(np.linalg.norm(w)) < 0.5

    # ----- physics -------------------------------------------------------------------------
    @property
    def pressure_pa(self) -> float:
        """Delivered (true) pressure (Pa): ground truth for tests and labels."""
        return self.regulator.pressure_pa if self.regulator is not None else 0.0

    def _apply_arm(self, ahead_s: float = 0.0) -> None:
        """Drive the arm to the setpoint extrapolated ahead_s (s) along its velocity and acceleration (`drive_arm`)."""
        drive_arm(pb, self._client, self._robot, *self._arm_target, ahead_s)

    def _finger_state(self) -> tuple[np.ndarray, np.ndarray]:
        if not self._finger_flat:
            return np.zeros((0, 0)), np.zeros((0, 0))
        states = pb.getJointStates(self._robot, self._finger_flat, physicsClientId=self._client)
        shape = (len(self._finger_joints), len(self._finger_joints[0]))
        return np.array([s[0] for s in states]).reshape(shape), np.array([s[1] for s in states]).reshape(shape)

    def _physics_step(self) -> float:
        """One physics step with the PRBM finger torques; returns the load-cell force (N)."""
        c, h = self._client, 1.0 / self.config.physics_hz
        self._apply_arm(self._since_command_s)
        self._since_command_s += h
        if self.regulator is not None:  # the finger chain: PRBM torques from the delivered pressure
            pressure = self.regulator.step(h)
            q, qd = self._finger_state()
            self.peak_finger_speed = max(self.peak_finger_speed, float(np.abs(qd).max()))
            tau = self._gripper.joint_torques(pressure, q, qd).ravel()
            pb.setJointMotorControlArray(
                self._robot, self._finger_flat, pb.TORQUE_CONTROL, forces=tau.tolist(), physicsClientId=c
            )
        self._gripper.on_step(h, self._object)
        if self._object_stepper is not None:
            self._object_stepper.on_step(h)
        self._pull()
        pb.stepSimulation(physicsClientId=c)
        self._sim_time += h
        return self._load_cell()

    def _pull(self) -> None:
        """The configured pull on the object, once it has been lifted (the world's doing, not a sensor's)."""
        pull = self.config.pull
        if pull is None or self._sim_time <= 0.0:
            return
        c = self._client
        pos = pb.getBasePositionAndOrientation(self._object, physicsClientId=c)[0]
        if self.pulled_at_s is None and pos[2] > self.object.start_pose.position[2] + pull.after_lift_m:
            self.pulled_at_s = self._sim_time
        if self.pulled_at_s is not None and self._sim_time - self.pulled_at_s < pull.duration_s:
            pb.applyExternalForce(self._object, -1, (0.0, 0.0, -pull.force_n), pos, pb.WORLD_FRAME, physicsClientId=c)

    def _break(self) -> None:
        """The object broke: it stays broken and shows it (dark, crushed red) in every camera and viewer."""
        self.broken_at_s = self._sim_time
        for link in range(-1, pb.getNumJoints(self._object, physicsClientId=self._client)):
            pb.changeVisualShape(self._object, link, rgbaColor=BROKEN_RGBA, physicsClientId=self._client)

    def _load_cell(self) -> float:
        c = self._client
        own = self._gripper.true_force_n(pb, c, self._object)  # a head that knows its own contacts
        if own is not None:
            return own
        contacts = pb.getContactPoints(bodyA=self._object, bodyB=self._robot, physicsClientId=c)
        if not contacts:
            return 0.0
        palm_orn = pb.getLinkState(self._robot, self._palm, physicsClientId=c)[5]
        axis = np.array(pb.getMatrixFromQuaternion(palm_orn, physicsClientId=c)).reshape(3, 3)[:, 0]
        return squeeze_force(contacts, self._finger_links, axis)

    # ----- cameras -------------------------------------------------------------------------
    def _render_wrist(self) -> CameraFrame:
        c = self._client
        pos, orn = pb.getLinkState(self._robot, self._palm, computeForwardKinematics=True, physicsClientId=c)[4:6]
        rot = np.array(pb.getMatrixFromQuaternion(orn)).reshape(3, 3)
        eye = np.array(pos) + rot @ WRIST_EYE_PALM
        target = np.array(pos) + rot @ WRIST_TARGET_PALM
        self._show_arm(set())
        return cameras.render(pb, c, self.config.wrist, eye, target, -rot[:, 2], self._sim_time)

    @staticmethod
    def _overhead_view() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Eye, target and up of the overhead camera: straight down on the pick area, image top towards -x."""
        return np.array([*OVERHEAD_CENTRE_XY, OVERHEAD_HEIGHT_M]), np.array([*OVERHEAD_CENTRE_XY, 0.0]), \
            np.array([-1.0, 0, 0])

    def _render_overhead(self) -> CameraFrame:
        """The overhead frame; the arm's links wholly outside its view are hidden while it renders (TinyRenderer
        shades every triangle it is given, seen or not: the arm at home cost 5 ms of a 8 ms frame)."""
        self._show_arm({link for link in self._arm_rgba if self._in_overhead_view(link)})
        return cameras.render(pb, self._client, self.config.overhead, *self._overhead_view(), self._sim_time)

    def _in_overhead_view(self, link: int) -> bool:
        """Whether an arm link's box (its collision box, widened by 2 cm for the visual mesh) can fall in the overhead
        image: the view's square footprint at the box's lowest point is the widest it has there."""
        lo, hi = (np.array(v) for v in pb.getAABB(self._robot, link, physicsClientId=self._client))
        half = (OVERHEAD_HEIGHT_M - lo[2]) * np.tan(np.radians(self.config.overhead.fov_deg) / 2) + 0.02
        centre = np.array(OVERHEAD_CENTRE_XY)
        return bool(np.all(lo[:2] <= centre + half) and np.all(hi[:2] >= centre - half))

    def true_overhead_mask(self) -> np.ndarray:
        """The object's true pixels (H, W) in the overhead view. Truth: for judging a plan (`eval planner`) only."""
        self._show_arm(set(self._arm_rgba))  # a hidden link is left out of the segmentation too: the arm covers what
        # it covers
        return cameras.segmentation(pb, self._client, self.config.overhead, *self._overhead_view()) == self._object

    def object_aabb(self) -> tuple[np.ndarray, np.ndarray]:
        """The object's world bounding box over all its links (m). Truth: for judging and reports only."""
        return self._aabb(self._object)

    def _show_arm(self, links: set[int]) -> None:
        """TinyRenderer draws every triangle: each camera shows only the arm's links it can see (none to the wrist
        camera, those in view to the overhead one), the others hidden (alpha 0). Only the links whose visibility
        changes are touched, and they stay so until the next frame asks otherwise: a changed colour costs the next
        frame about 1 ms (the wrist's frames, one after another, change none)."""
        for link in self._arm_rgba:
            visible = link in links
            if visible == (link in self._arm_shown):
                continue
            rgba = self._arm_rgba[link]
            pb.changeVisualShape(self._robot, link, rgbaColor=rgba if visible else (*rgba[:3], 0.0),
                                 physicsClientId=self._client)
        self._arm_shown = set(links)


def background_rgba(name: str) -> tuple[float, float, float, float]:
    """The table colour of a named background; KeyError names the known ones."""
    if name not in BACKGROUNDS:
        raise KeyError(f"unknown background {name!r} (known: {', '.join(BACKGROUNDS)})")
    return BACKGROUNDS[name]
