"""A universal jamming gripper as a 9 x 9 bed of pins (seed 001, sec. III).

No open model of a granular jamming membrane exists, and PyBullet's soft bodies did not lift
anything on this machine. This model keeps what the seed says a jamming grasp depends on:

- Fluid state: every pin hangs on a vertical slider pushed down by a constant-force spring
  (`soft_force_n`). Pressing the head onto an object pushes the pins over it up and lets the
  others slide down its sides, so the bed takes the object's shape. Pressing costs the sum of
  the springs: about 25 N with every pin in contact, the seed's footnote.
- Jamming (vacuum on): the vertical sliders lock where they are, and the membrane's contraction
  pulls every pin inwards on a radial slider under a force limit (`squeeze_force_n`). Pins that
  went down beside the object squeeze its sides; pins over it cannot.
- Suction: a pin pressed on an upward-facing surface and surrounded by pins that touch it too
  (a sealed patch of membrane) pulls that surface up with the head's vacuum over the patch it
  covers, `vacuum_pa * pitch_m**2`. The vacuum follows its setpoint with a first-order lag while
  jammed (none by default: the trial cell's instant vacuum) and vents at once when softened.

Sensors for a closed loop: `read_vacuum_pa` (the vacuum gauge), `sealed_pins` (how many pins
sucked in the last step) and `wrist_force_n` (a wrist force-torque sensor on the carrier, along the
head's vertical).

So holding grows with contact area and conformity: a small object is enveloped, a tall one is
squeezed over its height, a flat one offers no side to squeeze and only its sealed top to suck
on, and a grasp far from the centre of mass peels the patch off under the object's torque.

PyBullet refuses joint-state calls above 128 degrees of freedom per multibody, and the bed has
162: each row of 9 pins is its own multibody (18 joints), fixed to the carrier by a constraint;
that is also 3 to 5 times faster than one body. Pins do not collide with each other.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from sim_cell._pybullet import GRAVITY_M_S2

# Bullet's collision groups: 1 dynamic bodies, 2 static ones (the table). The pins (and the parallel
# jaws) are a group of their own that meets both but not itself.
PIN_GROUP = 0b100
WORLD_GROUP = 0b011


def ignore_carrier(pb: Any, client: int, bodies: list[int], carrier: int) -> None:
    """No collisions between a head's bodies and the arm that carries it: the head's housing keeps its pins and
    jaws off the arm, and a pin pushed up into the wrist's link pressed on it with 1.8 N, read by the wrist
    sensor as a load still hanging on a bed that had lost its object."""
    carrier_links = range(-1, pb.getNumJoints(carrier, physicsClientId=client))
    for body in bodies:
        for link in range(-1, pb.getNumJoints(body, physicsClientId=client)):
            for other in carrier_links:
                pb.setCollisionFilterPair(carrier, body, other, link, 0, physicsClientId=client)


@dataclass(frozen=True)
class JammingDesign:
    """Geometry and forces of the pin bed."""

    pins: int = 9  # pins per row and per column
    pitch_m: float = 0.0085  # pin spacing (m): the head is pins x pitch wide
    pin_radius_m: float = 0.0042  # capsule radius (m): a thin edge below it cannot be squeezed
    pin_length_m: float = 0.04  # capsule length between the caps (m)
    pin_mass_kg: float = 0.004  # (kg)
    travel_m: float = 0.045  # how far a pin can be pushed up (m)
    squeeze_travel_m: float = 0.007  # how far the membrane pulls a pin inwards (m)
    soft_force_n: float = 0.3  # spring push of one pin in the fluid state (N): 81 pins ~ 25 N
    lock_force_n: float = 60.0  # what a jammed pin resists along its slider (N)
    squeeze_force_n: float = 0.45  # inward pull of the membrane per pin when jammed (N)
    # Settled vacuum under the sealed membrane (Pa below ambient) when jammed: the effective pressure
    # difference over a sealed pin's patch (pitch x pitch), not the pump's line vacuum (tens of kPa).
    # It is this low because the membrane seals only part of each patch and the grains, not the object,
    # carry most of the pressure difference; 0.12 N / pitch^2 calibrates it to the bed's old per-pin
    # suction (0.12 N), which the planner's trials and evaluations were run with.
    seal_vacuum_pa: float = 0.12 / 0.0085**2  # ~1661 Pa
    vacuum_tau_s: float = 0.08  # first-order lag of the vacuum (s), for a cell that passes it to jam()
    vacuum_noise_pa: float = 200.0  # sigma of the vacuum gauge (Pa)
    ft_noise_n: float = 0.1  # sigma of the wrist force-torque sensor's force (N)
    suction_normal_z: float = 0.7  # a contact sucks only if its normal is this close to vertical
    suction_gap_m: float = 0.002  # suction still pulls across a gap this small (m): the membrane stretches
    friction: float = 1.2  # membrane friction coefficient
    row_mass_kg: float = 0.05  # each row's rail (kg)
    slider_mass_kg: float = 0.002  # each pin's radial slider (kg)
    rail_drop_m: float = 0.006  # radial sliders below the rail (m)
    slider_gap_m: float = 0.002  # from a radial slider to the top of its pin (m)

    @property
    def suction_force_n(self) -> float:
        """Pull of one sealed pin at the settled vacuum (N): derived, the force law uses the head's vacuum."""
        return self.seal_vacuum_pa * self.pitch_m**2

    @property
    def pin_push_n(self) -> float:
        """What one pin pushed up by a surface adds to the wrist sensor's reading (N): its spring and its weight."""
        return self.soft_force_n + self.pin_mass_kg * GRAVITY_M_S2

    @property
    def mass_kg(self) -> float:
        """The whole bed below its mount (kg): rails, sliders and pins."""
        return self.pins * (self.row_mass_kg + self.pins * (self.slider_mass_kg + self.pin_mass_kg))

    @property
    def head_width_m(self) -> float:
        """Width of the bed (m)."""
        return self.pins * self.pitch_m

    @property
    def pin_span_m(self) -> float:
        """From the head frame (the rails) down to a resting pin's lowest point (m)."""
        return self.rail_drop_m + self.slider_gap_m + self.pin_length_m + self.pin_radius_m

    def pin_xy(self, row: int, col: int) -> tuple[float, float]:
        """A pin's position in the head frame (m)."""
        mid = (self.pins - 1) / 2
        return ((col - mid) * self.pitch_m, (row - mid) * self.pitch_m)


class JammingHead:
    """The pin bed in one PyBullet client, hung below a carrier link by one constraint per row.

    The head frame's origin is the bed's centre at the sliders' origin, z up; the pins hang below it.
    rng: draws the sensors' noise (a seeded default, so readings repeat).
    """

    def __init__(self, design: JammingDesign, pb: Any, client: int, rng: np.random.Generator | None = None) -> None:
        self.design = design
        self._pb, self._c = pb, client
        self._rng = np.random.default_rng(0) if rng is None else rng
        self.rows: list[int] = []
        self.constraints: list[int] = []
        self.jammed = False
        self.vacuum_pa = 0.0  # the head's vacuum now (Pa below ambient)
        self._vacuum_setpoint_pa = 0.0  # what the vacuum goes to while jammed (Pa)
        self._vacuum_tau_s = 0.0  # its first-order lag (s); 0: at once
        self._sealed_pins: int = 0
        self._suction_n = 0.0  # total suction pull on the object in the last step (N)

    # ----- construction -------------------------------------------------------------------
    def build(self, pose: tuple[tuple, tuple], carrier: int = -1, carrier_link: int = -1) -> None:
        """Create the rows with the head frame at `pose` and fix them there.

        pose: (position, quaternion) of the head frame in the carrier link's frame, or in the world
        when carrier is -1 (a free head that `move_to` drives)."""
        pb, c, d = self._pb, self._c, self.design
        base = self._carrier_pose(carrier, carrier_link) if carrier >= 0 else ((0, 0, 0), (0, 0, 0, 1))
        for row in range(d.pins):
            body = self._build_row(row)
            local, local_orn = self._row_pose(row, pose)
            world, world_orn = pb.multiplyTransforms(*base, local, local_orn)
            pb.resetBasePositionAndOrientation(body, world, world_orn, physicsClientId=c)
            if carrier >= 0:
                cid = pb.createConstraint(carrier, carrier_link, body, -1, pb.JOINT_FIXED, (0, 0, 0), local, (0, 0, 0),
                                          parentFrameOrientation=local_orn, physicsClientId=c)
            else:
                cid = pb.createConstraint(body, -1, -1, -1, pb.JOINT_FIXED, (0, 0, 0), (0, 0, 0), local,
                                          childFrameOrientation=local_orn, physicsClientId=c)
            pb.changeConstraint(cid, maxForce=2000.0, physicsClientId=c)
            self.rows.append(body)
            self.constraints.append(cid)
        self._setup_joints()
        if carrier >= 0:
            ignore_carrier(pb, c, self.rows, carrier)

    def _row_pose(self, row: int, pose: tuple[tuple, tuple]) -> tuple[tuple, tuple]:
        rail = (0.0, (row - (self.design.pins - 1) / 2) * self.design.pitch_m, 0.0)
        return self._pb.multiplyTransforms(pose[0], pose[1], rail, (0, 0, 0, 1))

    def move_to(self, pose: tuple[tuple, tuple]) -> None:
        """Drive a free head (built with carrier -1) to `pose` in the world."""
        for row, cid in enumerate(self.constraints):
            pos, orn = self._row_pose(row, pose)
            self._pb.changeConstraint(cid, jointChildPivot=pos, jointChildFrameOrientation=orn, maxForce=2000.0,
                                      physicsClientId=self._c)

    def _carrier_pose(self, carrier: int, link: int) -> tuple[tuple, tuple]:
        pb, c = self._pb, self._c
        if link < 0:
            return pb.getBasePositionAndOrientation(carrier, physicsClientId=c)
        state = pb.getLinkState(carrier, link, computeForwardKinematics=True, physicsClientId=c)
        return state[4], state[5]

    def _build_row(self, row: int) -> int:
        """One row: a rail with, per pin, a radial slider and below it a vertical slider with the pin."""
        pb, c, d = self._pb, self._c, self.design
        rail_col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=(d.head_width_m / 2, d.pitch_m / 2, 0.004),
                                           physicsClientId=c)
        rail_vis = pb.createVisualShape(pb.GEOM_BOX, halfExtents=(d.head_width_m / 2, d.pitch_m / 2, 0.004),
                                        rgbaColor=(0.25, 0.25, 0.3, 1), physicsClientId=c)
        pin_col = pb.createCollisionShape(pb.GEOM_CAPSULE, radius=d.pin_radius_m, height=d.pin_length_m,
                                          physicsClientId=c)
        pin_vis = pb.createVisualShape(pb.GEOM_CAPSULE, radius=d.pin_radius_m, length=d.pin_length_m,
                                       rgbaColor=(0.15, 0.35, 0.75, 1), physicsClientId=c)
        masses, cols, viss, poss, parents, types, axes = [], [], [], [], [], [], []
        row_y = (row - (d.pins - 1) / 2) * d.pitch_m
        for col in range(d.pins):
            x, y = d.pin_xy(row, col)
            radial = -np.array([x, y, 0.0])
            n = np.linalg.norm(radial)
            radial = radial / n if n > 1e-9 else np.array([0.0, 0.0, 0.0])
            # radial slider on the rail at the pin's place (axis (0,0,0) for the centre pin: a fixed link)
            masses.append(d.slider_mass_kg)
            cols.append(-1)
            viss.append(-1)
            poss.append((x, y - row_y, -d.rail_drop_m))
            parents.append(0)
            types.append(pb.JOINT_PRISMATIC if n > 1e-9 else pb.JOINT_FIXED)
            axes.append(tuple(radial) if n > 1e-9 else (1.0, 0.0, 0.0))
            # vertical slider with the capsule below it
            masses.append(d.pin_mass_kg)
            cols.append(pin_col)
            viss.append(pin_vis)
            poss.append((0.0, 0.0, -(d.pin_length_m / 2 + d.slider_gap_m)))
            parents.append(len(masses) - 1)
            types.append(pb.JOINT_PRISMATIC)
            axes.append((0.0, 0.0, 1.0))
        k = len(masses)
        return pb.createMultiBody(
            baseMass=d.row_mass_kg, baseCollisionShapeIndex=rail_col, baseVisualShapeIndex=rail_vis,
            linkMasses=masses, linkCollisionShapeIndices=cols, linkVisualShapeIndices=viss,
            linkPositions=poss, linkOrientations=[(0, 0, 0, 1)] * k, linkInertialFramePositions=[(0, 0, 0)] * k,
            linkInertialFrameOrientations=[(0, 0, 0, 1)] * k, linkParentIndices=parents, linkJointTypes=types,
            linkJointAxis=axes, physicsClientId=c,
        )

    def _setup_joints(self) -> None:
        pb, c, d = self._pb, self._c, self.design
        for body in self.rows:
            pb.setCollisionFilterGroupMask(body, -1, PIN_GROUP, WORLD_GROUP, physicsClientId=c)
            for j in range(pb.getNumJoints(body, physicsClientId=c)):
                pb.setCollisionFilterGroupMask(body, j, PIN_GROUP, WORLD_GROUP, physicsClientId=c)
                pb.changeDynamics(body, j, lateralFriction=d.friction, jointLowerLimit=0.0,
                                  jointUpperLimit=d.travel_m if j % 2 else d.squeeze_travel_m,
                                  linearDamping=0.0, angularDamping=0.0, physicsClientId=c)
        self.soften()

    def remove(self) -> None:
        """Take the rows and their constraints out of the world."""
        for cid in self.constraints:
            self._pb.removeConstraint(cid, physicsClientId=self._c)
        for body in self.rows:
            self._pb.removeBody(body, physicsClientId=self._c)
        self.rows, self.constraints = [], []

    # ----- actuation ----------------------------------------------------------------------
    def _radial(self, body: int) -> list[int]:
        return [j for j in range(0, 2 * self.design.pins, 2)
                if self._pb.getJointInfo(body, j, physicsClientId=self._c)[2] == self._pb.JOINT_PRISMATIC]

    def soften(self, push_n: float | None = None) -> None:
        """Fluid state: pins hang on their springs, radial sliders back at rest; the vacuum vents at once.

        push_n: each pin's push down (N); None: the springs' `soft_force_n`. A release puffs air into the
        membrane: the pins push the object out of the bed instead of keeping hold of it as it rises."""
        pb, c, d = self._pb, self._c, self.design
        push = d.soft_force_n if push_n is None else push_n
        self.jammed = False
        self.vacuum_pa = self._vacuum_setpoint_pa = 0.0  # vented
        for body in self.rows:
            vertical = list(range(1, 2 * d.pins, 2))
            pb.setJointMotorControlArray(body, vertical, pb.POSITION_CONTROL, targetPositions=[0.0] * d.pins,
                                         forces=[push] * d.pins, positionGains=[0.05] * d.pins,
                                         physicsClientId=c)
            radial = self._radial(body)
            pb.setJointMotorControlArray(body, radial, pb.POSITION_CONTROL, targetPositions=[0.0] * len(radial),
                                         forces=[d.lock_force_n] * len(radial), physicsClientId=c)

    def jam(self, vacuum_pa: float | None = None, tau_s: float = 0.0) -> None:
        """Vacuum on: lock the pins where they are and contract the membrane inwards.

        vacuum_pa: the vacuum's setpoint (Pa below ambient; None: the design's seal_vacuum_pa).
        tau_s: the vacuum's first-order lag towards it (s), advanced by `apply_suction`; 0 (the default,
        the trial cell's behaviour) sets it at once. An arm-mounted cell passes design.vacuum_tau_s."""
        pb, c, d = self._pb, self._c, self.design
        self.jammed = True
        self._vacuum_setpoint_pa = d.seal_vacuum_pa if vacuum_pa is None else max(0.0, float(vacuum_pa))
        self._vacuum_tau_s = max(0.0, float(tau_s))
        if self._vacuum_tau_s == 0.0:
            self.vacuum_pa = self._vacuum_setpoint_pa
        for body in self.rows:
            vertical = list(range(1, 2 * d.pins, 2))
            q = [s[0] for s in pb.getJointStates(body, vertical, physicsClientId=c)]
            pb.setJointMotorControlArray(body, vertical, pb.POSITION_CONTROL, targetPositions=q,
                                         forces=[d.lock_force_n] * d.pins, physicsClientId=c)
            radial = self._radial(body)
            pb.setJointMotorControlArray(body, radial, pb.POSITION_CONTROL,
                                         targetPositions=[d.squeeze_travel_m] * len(radial),
                                         forces=[d.squeeze_force_n] * len(radial), positionGains=[0.05] * len(radial),
                                         physicsClientId=c)

    def apply_suction(self, obj: int, dt_s: float = 1.0 / 240.0) -> int:
        """Per physics step while jammed: advance the vacuum by `dt_s` (s), and let the sealed pins on
        upward-facing surfaces pull the object up with vacuum_pa * pitch_m**2 (N) each.

        Returns the number of sucking pins (also `sealed_pins`)."""
        if not self.jammed:
            self._sealed_pins, self._suction_n = 0, 0.0
            return 0
        pb, c, d = self._pb, self._c, self.design
        self._advance_vacuum(dt_s)
        force_n = self.vacuum_pa * d.pitch_m**2  # the sealed patch a pin's membrane covers
        sealed = self._sealed_contacts(obj)
        for row, contact in sealed:
            pb.applyExternalForce(obj, -1, (0.0, 0.0, force_n), contact[5], pb.WORLD_FRAME, physicsClientId=c)
            # and its reaction on the membrane: the patch pulls the pin down as hard as it pulls the object up.
            # Without it the bed never carried a suction-held object's weight: a wrist sensor on an arm read the
            # object pressed up into the pins (+0.5 N for a lifted T) and the loop called it lost
            pb.applyExternalForce(row, contact[4], (0.0, 0.0, -force_n), contact[6], pb.WORLD_FRAME, physicsClientId=c)
        self._sealed_pins, self._suction_n = len(sealed), len(sealed) * force_n
        return self._sealed_pins

    def _advance_vacuum(self, dt_s: float) -> None:
        """First-order lag of the vacuum towards its setpoint over `dt_s` (s); at once for a lag of 0."""
        if self._vacuum_tau_s <= 0.0:
            self.vacuum_pa = self._vacuum_setpoint_pa
            return
        alpha = 1.0 - math.exp(-dt_s / self._vacuum_tau_s)
        self.vacuum_pa += (self._vacuum_setpoint_pa - self.vacuum_pa) * alpha

    def _sealed_contacts(self, obj: int) -> list[tuple[int, tuple]]:
        """(row body, contact) per sealed pin: touching an upward face of the object, its four neighbours touching it."""
        pb, c, d = self._pb, self._c, self.design
        touching: dict[tuple[int, int], tuple] = {}
        for r, body in enumerate(self.rows):
            for contact in pb.getContactPoints(bodyA=obj, bodyB=body, physicsClientId=c):
                link = contact[4]
                if link % 2 == 1 and contact[8] < d.suction_gap_m:
                    touching[(r, link // 2)] = (body, contact)
        sealed = []
        for (r, col), (body, contact) in touching.items():
            # the normal on the pin points at the object: down when the pin sits on an upward face
            if -contact[7][2] < d.suction_normal_z:
                continue
            neighbours = ((r + 1, col), (r - 1, col), (r, col + 1), (r, col - 1))
            if all(n in touching for n in neighbours):
                sealed.append((body, contact))
        return sealed

    # ----- sensors ------------------------------------------------------------------------
    def wrist_force_n(self) -> float:
        """A wrist force-torque sensor on the carrier, tared in free air: the push up on the bed along
        the head's vertical (N; positive when pressing down on something, negative when a held object
        pulls it down), with the sensor's noise.

        The sum over the contacts of the bed (rails and pins) with any other body of the normal force
        along the head's z axis, less the suction's pull on the object (applied to the object alone by
        `apply_suction`; its reaction pulls the membrane down). Pressing, it exceeds `press_force_n` by the
        pushed pins' own weight (pin_mass_kg * g each, ~13 %): the object carries that too.
        Contact friction is left out: PyBullet reports its direction in its own internal order of the pair,
        whichever body was queried (the sign flipped when a box was made after the head instead of
        before), so which body it pushes cannot be told; a squeezed object's weight carried by friction
        is missed (holding a 0.1 kg cube by suction and squeeze it read -1.4 N, not -0.98 N)."""
        pb, c = self._pb, self._c
        up = self._head_up()
        push_n = -self._suction_n * up[2]
        for body in self.rows:
            for contact in pb.getContactPoints(bodyA=body, physicsClientId=c):
                if contact[2] not in self.rows:  # contactNormalOnB points from the other body at the bed
                    push_n += contact[9] * float(np.dot(contact[7], up))
        return float(push_n + self._rng.normal(0.0, self.design.ft_noise_n))

    def _head_up(self) -> np.ndarray:
        """The head's z axis in the world (the middle row's, rigidly fixed to the carrier with the others)."""
        orn = self._pb.getBasePositionAndOrientation(self.rows[len(self.rows) // 2], physicsClientId=self._c)[1]
        return np.array(self._pb.getMatrixFromQuaternion(orn)).reshape(3, 3)[:, 2]

    @property
    def sealed_pins(self) -> int:
        """How many pins sucked in the last `apply_suction` step (0 when softened)."""
        return self._sealed_pins

    def read_vacuum_pa(self) -> float:
        """The vacuum gauge (Pa below ambient): the head's vacuum with the gauge's noise."""
        return float(self.vacuum_pa + self._rng.normal(0.0, self.design.vacuum_noise_pa))

    def contact_pins(self, obj: int) -> int:
        """How many pins touch the object now."""
        pb, c = self._pb, self._c
        pins = set()
        for r, body in enumerate(self.rows):
            for contact in pb.getContactPoints(bodyA=obj, bodyB=body, physicsClientId=c):
                if contact[4] % 2 == 1:
                    pins.add((r, contact[4]))
        return len(pins)

    def press_force_n(self) -> float:
        """The bed's spring push on what is under it (N): soft force per pin pushed off its rest."""
        pb, c, d = self._pb, self._c, self.design
        pushed = 0
        for body in self.rows:
            states = pb.getJointStates(body, list(range(1, 2 * d.pins, 2)), physicsClientId=c)
            pushed += sum(1 for s in states if s[0] > 0.001)
        return pushed * d.soft_force_n
