"""The soft objects the grippers squeeze and lift (sim_cell/objects/soft.py), in real PyBullet: they rest, a press
dents a face and is pushed back harder the deeper, the dent shows in a camera, the cell's load cell reads the squeeze,
and the camera worker's mirror shows the dent as the cell does."""

from __future__ import annotations

import time
from collections.abc import Iterator

import numpy as np
import pytest

from controllers.grasp import top_down
from controllers.motion import JointMove, MotionLimits, Setpoint
from sim_cell import cameras
from sim_cell._pybullet import GRAVITY_M_S2, BoundClient, pb
from sim_cell.camera_stream import CameraStream
from sim_cell.cameras import CameraConfig
from sim_cell.deformable import MATERIALS, GripBody, build_grip_body, grip_mass_kg
from sim_cell.interface import ArmSetpoint, Command
from sim_cell.objects import DEFORMABLE_SUITE, OBJECTS
from sim_cell.world import CellConfig, SimCell
from tests.sim_cell.test_origami import _hold

DT_S = 1.0 / 240.0  # the cell's physics step (s)
PUSHER_HALF_M = (0.006, 0.012, 0.013)  # a finger's pad: 24 mm across, 26 mm tall (m)


class Bench:
    """A table, one material's soft object on it and a force-driven pusher on a slide against its +x face."""

    def __init__(self, material: str) -> None:
        self.client = c = pb.connect(pb.DIRECT)
        self.pb = BoundClient(c)
        pb.setGravity(0, 0, -GRAVITY_M_S2, physicsClientId=c)
        pb.setTimeStep(DT_S, physicsClientId=c)
        pb.setPhysicsEngineParameter(numSolverIterations=50, physicsClientId=c)
        table = self.pb.createCollisionShape(pb.GEOM_BOX, halfExtents=(0.3, 0.3, 0.02))
        self.pb.createMultiBody(0, table, basePosition=(0, 0, -0.02))
        self.material = MATERIALS[material]
        self.body = build_grip_body(self.pb, self.material)
        size = self.material.grip.size_m
        self.pb.resetBasePositionAndOrientation(self.body, (0, 0, size[2] / 2 + 0.001), (0, 0, 0, 1))
        for link in range(-1, self.pb.getNumJoints(self.body)):
            self.pb.changeDynamics(self.body, link, lateralFriction=1.0, frictionAnchor=True)
        self.springs = GripBody(self.pb, self.body, self.material)
        self.wall = self._wall(-size[0] / 2)  # the other face leans on a wall: the press does not push it away
        self.pusher = self._pusher(size[0] / 2 + PUSHER_HALF_M[0] + 0.003, size[2] / 2 + 0.005)

    def _wall(self, x: float) -> int:
        half = (0.005, 0.04, 0.03)
        col = self.pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half)
        return self.pb.createMultiBody(0, col, basePosition=(x - half[0] - 0.0002, 0, 0.03))

    def _pusher(self, x: float, z: float) -> int:
        col = self.pb.createCollisionShape(pb.GEOM_BOX, halfExtents=PUSHER_HALF_M)
        unseen = self.pb.createVisualShape(pb.GEOM_BOX, halfExtents=PUSHER_HALF_M, rgbaColor=(1, 1, 1, 0))
        body = self.pb.createMultiBody(
            0, -1, basePosition=(x, 0, z), linkMasses=[0.05], linkCollisionShapeIndices=[col],
            linkVisualShapeIndices=[unseen], linkPositions=[(0, 0, 0)], linkOrientations=[(0, 0, 0, 1)],
            linkInertialFramePositions=[(0, 0, 0)], linkInertialFrameOrientations=[(0, 0, 0, 1)], linkParentIndices=[0],
            linkJointTypes=[pb.JOINT_PRISMATIC], linkJointAxis=[(-1, 0, 0)])  # positive: towards the object
        self.pb.setJointMotorControl2(body, 0, pb.VELOCITY_CONTROL, force=0.0)
        return body

    def run(self, seconds: float, push_n: float = 0.0) -> None:
        """Physics for a while, the pusher pressed on with push_n (N) (damped: it comes to rest)."""
        for _ in range(int(seconds / DT_S)):
            self.springs.on_step(DT_S)
            speed = self.pb.getJointState(self.pusher, 0)[1]
            self.pb.setJointMotorControl2(self.pusher, 0, pb.TORQUE_CONTROL, force=push_n - 2.0 * speed)
            self.pb.stepSimulation()

    def render(self) -> np.ndarray:
        """A camera above the object's +x corner, looking down on the pressed face (H, W, 3)."""
        eye, target = np.array([0.06, -0.1, 0.12]), np.array([0.02, 0.0, 0.03])
        return cameras.render(pb, self.client, CameraConfig(width=160, height=120), eye, target,
                              np.array([0.0, 0.0, 1.0]), 0.0).rgb

    def close(self) -> None:
        pb.disconnect(physicsClientId=self.client)


@pytest.fixture(scope="module")
def sponge_presses() -> Iterator[tuple[list[tuple[float, np.ndarray, float]], np.ndarray, np.ndarray]]:
    """The sponge pressed ever harder: per push (N) its columns' depths (m) and the +x face's springs' push (N); the
    camera's image at rest and at the hardest push."""
    bench = Bench("sponge")
    try:
        bench.run(0.5)
        rest = bench.render()
        presses = []
        for push in (0.5, 1.0, 2.0):
            bench.run(1.5, push)
            presses.append((push, bench.springs.state()[0], bench.springs.spring_push_n()[1]))
        yield presses, rest, bench.render()
    finally:
        bench.close()


def _sticks_n(material: str) -> float:
    """The most a face's columns' friction sticks can hold of a press (N)."""
    g = MATERIALS[material].grip
    return g.columns[0] * g.columns[1] * g.friction_n


def test_the_registry_lists_the_soft_objects() -> None:
    assert DEFORMABLE_SUITE == ("soft-sponge", "soft-bottle", "soft-tissue", "soft-tube")
    for name in DEFORMABLE_SUITE:
        odef, material = OBJECTS[name], MATERIALS[name.removeprefix("soft-")]
        assert odef.category == "deformable" and odef.squeeze_along_x and odef.stepper is not None
        assert odef.force_limit_n == material.grip.force_limit_n < material.force_limit_n  # its face bottoms out
        assert odef.break_force_n == odef.force_limit_n  # squeezed past its limit, it is crushed
        assert 0.02 <= grip_mass_kg(material.grip) <= 0.08  # a real sponge's, bottle's ... mass (kg)


@pytest.mark.parametrize("material", sorted(MATERIALS))
def test_each_soft_object_rests_without_its_columns_drifting(material: str) -> None:
    bench = Bench(material)
    try:
        bench.run(1.0)
        z, v = bench.springs.state()
        pos = bench.pb.getBasePositionAndOrientation(bench.body)[0]
    finally:
        bench.close()
    assert np.abs(z).max() < 5e-4 and np.abs(v).max() < 5e-3  # within the sticks' band: friction / stiffness
    assert pos[2] == pytest.approx(MATERIALS[material].grip.size_m[2] / 2, abs=0.002)  # standing on its core


def test_a_pressed_face_gives_and_pushes_back_harder_the_deeper(sponge_presses) -> None:
    presses, _, _ = sponge_presses
    deepest = [-z[len(z) // 2:].min() for _, z, _ in presses]  # the pressed (+x) face's deepest column (m)
    assert 0.0005 < deepest[0] < deepest[1] < deepest[2] < MATERIALS["sponge"].grip.travel_m  # mm at 0.5 to 2 N
    for push, z, spring_n in presses:
        assert spring_n == pytest.approx(push, abs=_sticks_n("sponge") + 0.05 * push)  # at rest the face's springs
        # carry the push, but for what the columns' sticks hold
        wall, pad = z[: len(z) // 2], z[len(z) // 2:]
        assert np.ptp(wall) < 3e-4  # the wall presses its whole face in evenly ...
        assert np.ptp(pad) > 0.4 * -pad.min()  # ... the pad dents its face: the columns under it go deepest


def test_the_dent_shows_in_a_camera(sponge_presses) -> None:
    _, rest, pressed = sponge_presses
    changed = np.abs(rest.astype(int) - pressed.astype(int)).sum(axis=2) > 30
    assert changed.sum() > 40, changed.sum()  # the pusher is unseen: what changed is the columns


def _grip(cell: SimCell, pressure_pa: float, seconds: float) -> list[float]:
    """Down to the object at its grasp pose, then hold the pressure; the load cell's readings while holding (N)."""
    target = top_down(np.array(cell.object.start_pose.position), cell.object.grip_yaw_rad)
    obs = cell.observe(False, False)
    move = JointMove(Setpoint(obs.arm_q, np.zeros(7), np.zeros(7)), cell.inverse_kinematics(target, obs.arm_q),
                     MotionLimits(), cell.control_dt_s)
    while not move.finished:
        s = move.update()
        cell.act(Command(ArmSetpoint(s.q, s.qd), 0.0))
        cell.step()
    return _hold(cell, pressure_pa, seconds)


@pytest.fixture(scope="module")
def gripped_sponge() -> Iterator[tuple[SimCell, list[float]]]:
    """The origami gripper squeezing the soft sponge on the table; the load cell's readings."""
    with SimCell(CellConfig(object="soft-sponge")) as cell:
        yield cell, _grip(cell, 60e3, 2.0)


def test_in_the_cell_the_load_cell_reads_the_squeeze_its_springs_carry(gripped_sponge) -> None:
    cell, forces = gripped_sponge
    springs = cell._object_stepper
    z, v = springs.state()
    assert z.min() < -0.001 and np.abs(v).max() < 0.01  # dented, and at rest
    read = float(np.mean(forces[-20:]))
    carried = float(np.mean(springs.spring_push_n()))  # the two faces' springs: each carries the squeeze
    assert 0.5 < read < 5.0
    assert read == pytest.approx(carried, abs=_sticks_n("sponge") + 0.03 * read), (read, springs.spring_push_n())


def test_a_mirror_and_the_camera_worker_show_the_dent_as_the_cell_does(gripped_sponge) -> None:
    cell, _ = gripped_sponge
    own = cell.shoot(True, True)
    with SimCell(cell.config) as mirror:
        mirror.show(cell.scene())
        shown = mirror.shoot(True, True)
        for name in ("wrist", "overhead"):
            assert np.array_equal(getattr(own, name).rgb, getattr(shown, name).rgb), name
        with CameraStream(cell, 1, pipelined=True) as stream:
            deadline = time.monotonic() + 120.0  # a guard against a worker that never builds
            while not stream._worker_free():
                assert stream._worker is not None and time.monotonic() < deadline, "no worker"
                time.sleep(0.01)
            stream.trigger(0, wrist=True, overhead=False)
            worker = stream.deliver(1)
        assert stream.rendered_there == 1 and worker is not None
    assert np.array_equal(worker.wrist.rgb, own.wrist.rgb)
