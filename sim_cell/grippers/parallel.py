"""The seed's two-jaw parallel plate gripper: stiff plates on prismatic joints, force-limited.

The jaws close at a fixed speed until each meets the object, then press with at most
`grip_force_n`: the motor's force limit is the grip force, as in a servo gripper with a
current limit. Both jaws are driven towards the middle, so the object is centred.

`command_force` lowers that limit for a gentler grip, and `read` gives what a current-sensing
electric gripper reports: the drive force (from its motor current), the opening (from its encoders)
and the closing speed, with the sensor's noise and resolution.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from sim_cell.grippers.jamming import PIN_GROUP, WORLD_GROUP, ignore_carrier


@dataclass(frozen=True)
class ParallelJawDesign:
    """Geometry and limits of the two-jaw gripper."""

    max_opening_m: float = 0.085  # inner span between the plates when open (m)
    jaw_size_m: tuple[float, float, float] = (0.008, 0.022, 0.045)  # thickness, width, height of a plate (m)
    grip_force_n: float = 25.0  # force limit of each jaw's drive (N)
    close_speed_m_s: float = 0.05  # closing speed of each jaw (m/s)
    friction: float = 1.0  # plate friction coefficient
    spin_friction_m: float = 0.004  # torsional friction of a pad's contact patch (m): mu * 2/3 * its radius (~6 mm)
    palm_mass_kg: float = 0.3  # (kg)
    jaw_mass_kg: float = 0.05  # (kg)
    effort_noise_n: float = 0.05  # sigma of the drive-force reading (N): motor-current noise
    effort_resolution_n: float = 0.02  # step of the drive-force reading (N)
    encoder_resolution_m: float = 0.0001  # step of the opening reading (m): 0.1 mm

    @property
    def reach_m(self) -> float:
        """From the head frame (the palm's lower face) down to the plates' lower edge (m)."""
        return self.jaw_size_m[2]


@dataclass(frozen=True)
class JawReading:
    """What the gripper's own sensors report, one sample."""

    effort_n: float  # drive force (N), the mean of the two jaws' drives: the squeeze on a held object
    opening_m: float  # span between the plates (m), from the joint encoders
    speed_m_s: float  # closing speed of a jaw (m/s), the mean of the two; negative while opening


class ParallelJawHead:
    """The two-jaw gripper in one PyBullet client: a palm with two prismatic jaws along its x axis.

    rng: draws the sensor noise (a seeded default, so readings repeat)."""

    def __init__(self, design: ParallelJawDesign, pb: Any, client: int, rng: np.random.Generator | None = None) -> None:
        self.design = design
        self._pb, self._c = pb, client
        self._rng = np.random.default_rng(0) if rng is None else rng
        self.body = -1
        self.constraint = -1
        self.closed = False

    def build(self, pose: tuple[tuple, tuple], carrier: int = -1, carrier_link: int = -1) -> None:
        """Create the gripper with its head frame at `pose` (in the carrier link's frame, or the world for -1)."""
        pb, c, d = self._pb, self._c, self.design
        t, w, h = d.jaw_size_m
        palm_half = (d.max_opening_m / 2 + t + 0.01, w / 2 + 0.005, 0.01)
        palm_col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=palm_half, physicsClientId=c)
        palm_vis = pb.createVisualShape(pb.GEOM_BOX, halfExtents=palm_half, rgbaColor=(0.3, 0.3, 0.35, 1),
                                        physicsClientId=c)
        jaw_col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=(t / 2, w / 2, h / 2), physicsClientId=c)
        jaw_vis = pb.createVisualShape(pb.GEOM_BOX, halfExtents=(t / 2, w / 2, h / 2),
                                       rgbaColor=(0.75, 0.55, 0.15, 1), physicsClientId=c)
        x = d.max_opening_m / 2 + t / 2
        self.body = pb.createMultiBody(
            baseMass=d.palm_mass_kg, baseCollisionShapeIndex=palm_col, baseVisualShapeIndex=palm_vis,
            basePosition=(0, 0, 0), linkMasses=[d.jaw_mass_kg] * 2, linkCollisionShapeIndices=[jaw_col] * 2,
            linkVisualShapeIndices=[jaw_vis] * 2, linkPositions=[(-x, 0, -h / 2 - 0.01), (x, 0, -h / 2 - 0.01)],
            linkOrientations=[(0, 0, 0, 1)] * 2, linkInertialFramePositions=[(0, 0, 0)] * 2,
            linkInertialFrameOrientations=[(0, 0, 0, 1)] * 2, linkParentIndices=[0, 0],
            linkJointTypes=[pb.JOINT_PRISMATIC] * 2, linkJointAxis=[(1, 0, 0), (-1, 0, 0)], physicsClientId=c,
        )
        if carrier >= 0:
            base = _link_pose(pb, c, carrier, carrier_link)
            world = pb.multiplyTransforms(*base, *pose)
            pb.resetBasePositionAndOrientation(self.body, *world, physicsClientId=c)
            self.constraint = pb.createConstraint(carrier, carrier_link, self.body, -1, pb.JOINT_FIXED, (0, 0, 0),
                                                  pose[0], (0, 0, 0), parentFrameOrientation=pose[1],
                                                  physicsClientId=c)
        else:
            pb.resetBasePositionAndOrientation(self.body, *pose, physicsClientId=c)
            self.constraint = pb.createConstraint(self.body, -1, -1, -1, pb.JOINT_FIXED, (0, 0, 0), (0, 0, 0),
                                                  pose[0], childFrameOrientation=pose[1], physicsClientId=c)
        pb.changeConstraint(self.constraint, maxForce=3000.0, physicsClientId=c)
        if carrier >= 0:
            ignore_carrier(pb, c, [self.body], carrier)
        for link in (-1, 0, 1):
            pb.setCollisionFilterGroupMask(self.body, link, PIN_GROUP, WORLD_GROUP, physicsClientId=c)
            pb.changeDynamics(self.body, link, lateralFriction=d.friction, frictionAnchor=True,
                              spinningFriction=d.spin_friction_m if link >= 0 else 0.0, physicsClientId=c)
        for j in (0, 1):
            pb.changeDynamics(self.body, j, jointLowerLimit=0.0, jointUpperLimit=d.max_opening_m / 2,
                              physicsClientId=c)
        self.open()

    def move_to(self, pose: tuple[tuple, tuple]) -> None:
        """Drive a free gripper (built with carrier -1) to `pose` in the world."""
        self._pb.changeConstraint(self.constraint, jointChildPivot=pose[0], jointChildFrameOrientation=pose[1],
                                  maxForce=3000.0, physicsClientId=self._c)

    def remove(self) -> None:
        """Take the gripper and its constraint out of the world."""
        self._pb.removeConstraint(self.constraint, physicsClientId=self._c)
        self._pb.removeBody(self.body, physicsClientId=self._c)
        self.body = self.constraint = -1

    def open(self, opening_m: float | None = None) -> None:
        """Open the jaws to `opening_m` (m; None: fully)."""
        d = self.design
        span = d.max_opening_m if opening_m is None else min(opening_m, d.max_opening_m)
        travel = (d.max_opening_m - span) / 2
        self.closed = False
        self._pb.setJointMotorControlArray(self.body, [0, 1], self._pb.POSITION_CONTROL, targetPositions=[travel] * 2,
                                           forces=[d.grip_force_n] * 2, physicsClientId=self._c)

    def close(self) -> None:
        """Close both jaws at the closing speed, each pressing with at most the force limit."""
        self.command_force(self.design.grip_force_n)

    def command_force(self, force_n: float) -> None:
        """Close both jaws at the closing speed, each drive's force capped at `force_n` (N).

        A current-limited drive: the jaws move at `close_speed_m_s` until they meet the object, then
        squeeze it with the cap. The cap is clipped to [0, grip_force_n]."""
        d = self.design
        cap_n = float(np.clip(force_n, 0.0, d.grip_force_n))
        self.closed = True
        self._pb.setJointMotorControlArray(self.body, [0, 1], self._pb.VELOCITY_CONTROL,
                                           targetVelocities=[d.close_speed_m_s] * 2, forces=[cap_n] * 2,
                                           physicsClientId=self._c)

    def read(self) -> JawReading:
        """The gripper's sensors now: drive force (N), opening (m), closing speed (m/s).

        The drive force is each joint's applied motor force over the last step (getJointState's [3]):
        for a velocity- or position-controlled joint PyBullet reports the motor constraint's impulse
        over the step, which at rest against an object equals the contact's normal force on that jaw
        (checked within 1 % on a box at 2, 5, 10 and 25 N), and is ~0 while the jaws close freely
        (they slide without friction). The joint reaction forces (getJointState's [2]) read zeros
        unless enableJointForceTorqueSensor is on, and then give the whole 6-axis wrench through the
        joint (the plate's weight and side loads too), not the drive's push that a current sensor sees."""
        d = self.design
        states = self._pb.getJointStates(self.body, [0, 1], physicsClientId=self._c)
        drive_n = float(np.mean([abs(s[3]) for s in states]))
        effort_n = max(0.0, _quantise(drive_n + self._rng.normal(0.0, d.effort_noise_n), d.effort_resolution_n))
        opening_m = _quantise(d.max_opening_m - sum(s[0] for s in states), d.encoder_resolution_m)
        speed_m_s = float(np.mean([s[1] for s in states]))
        return JawReading(effort_n=effort_n, opening_m=opening_m, speed_m_s=speed_m_s)

    def opening_m(self) -> float:
        """Span between the plates now (m)."""
        q = [s[0] for s in self._pb.getJointStates(self.body, [0, 1], physicsClientId=self._c)]
        return self.design.max_opening_m - sum(q)

    def contact_links(self, obj: int) -> set[int]:
        """Which jaws (0, 1) touch the object."""
        contacts = self._pb.getContactPoints(bodyA=obj, bodyB=self.body, physicsClientId=self._c)
        return {c[4] for c in contacts if c[4] in (0, 1)}


def _quantise(value: float, step: float) -> float:
    """`value` rounded to the nearest multiple of `step` (a sensor's resolution); step 0 leaves it."""
    return float(round(value / step) * step) if step > 0 else float(value)


def _link_pose(pb: Any, client: int, body: int, link: int) -> tuple[tuple, tuple]:
    if link < 0:
        return pb.getBasePositionAndOrientation(body, physicsClientId=client)
    state = pb.getLinkState(body, link, computeForwardKinematics=True, physicsClientId=client)
    return state[4], state[5]
