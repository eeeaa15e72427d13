"""The seed's two-jaw parallel plate gripper: stiff plates on prismatic joints, force-limited.

The jaws close at a fixed speed until each meets the object, then press with at most
`grip_force_n`: the motor's force limit is the grip force, as in a servo gripper with a
current limit. Both jaws are driven towards the middle, so the object is centred.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from sim_cell.grippers.jamming import PIN_GROUP, WORLD_GROUP


@dataclass(frozen=True)
class ParallelJawDesign:
    """Geometry and limits of the two-jaw gripper."""

    max_opening_m: float = 0.085  # inner span between the plates when open (m)
    jaw_size_m: tuple[float, float, float] = (0.008, 0.022, 0.045)  # thickness, width, height of a plate (m)
    grip_force_n: float = 25.0  # force limit of each jaw's drive (N)
    close_speed_m_s: float = 0.05  # closing speed of each jaw (m/s)
    friction: float = 1.0  # plate friction coefficient
    palm_mass_kg: float = 0.3  # (kg)
    jaw_mass_kg: float = 0.05  # (kg)

    @property
    def reach_m(self) -> float:
        """From the head frame (the palm's lower face) down to the plates' lower edge (m)."""
        return self.jaw_size_m[2]


class ParallelJawHead:
    """The two-jaw gripper in one PyBullet client: a palm with two prismatic jaws along its x axis."""

    def __init__(self, design: ParallelJawDesign, pb: Any, client: int) -> None:
        self.design = design
        self._pb, self._c = pb, client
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
        for link in (-1, 0, 1):
            pb.setCollisionFilterGroupMask(self.body, link, PIN_GROUP, WORLD_GROUP, physicsClientId=c)
            pb.changeDynamics(self.body, link, lateralFriction=d.friction, frictionAnchor=True, physicsClientId=c)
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
        d = self.design
        self.closed = True
        self._pb.setJointMotorControlArray(self.body, [0, 1], self._pb.VELOCITY_CONTROL,
                                           targetVelocities=[d.close_speed_m_s] * 2, forces=[d.grip_force_n] * 2,
                                           physicsClientId=self._c)

    def opening_m(self) -> float:
        """Span between the plates now (m)."""
        q = [s[0] for s in self._pb.getJointStates(self.body, [0, 1], physicsClientId=self._c)]
        return self.design.max_opening_m - sum(q)

    def contact_links(self, obj: int) -> set[int]:
        """Which jaws (0, 1) touch the object."""
        contacts = self._pb.getContactPoints(bodyA=obj, bodyB=self.body, physicsClientId=self._c)
        return {c[4] for c in contacts if c[4] in (0, 1)}


def _link_pose(pb: Any, client: int, body: int, link: int) -> tuple[tuple, tuple]:
    if link < 0:
        return pb.getBasePositionAndOrientation(body, physicsClientId=client)
    state = pb.getLinkState(body, link, computeForwardKinematics=True, physicsClientId=client)
    return state[4], state[5]
