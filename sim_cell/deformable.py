"""Pseudo-deformable objects: a surface of rigid columns, each on a prismatic joint, held by springs to its rest and to
its neighbours.

PyBullet's FEM soft bodies render and dent visibly, but their contact force is usable only in a narrow window (a
round tip, a coarse mesh, <= 5 mm/s), finer meshes let a rod sink at about zero force (bullet3 #4568), they have no
hysteresis, and 486 nodes cost 20 ms a step. Columns give a clean force, a visible dent and a hysteresis set by two
numbers: each column's slide has Coulomb friction (loading reads more than unloading at the same depth) and viscous
damping (a fast press reads more than a slow one). The surface pulls its neighbours along through the coupling
springs, so a press dents a neighbourhood as a sponge does, and a stiff coupling makes a shell that gives as a whole.

    column i: m z_i'' = -k z_i - sum_j kc_ij (z_i - z_j) - c z_i' - friction(z_i') + contact      (z <= 0: pressed)

The springs and the damping are applied as joint forces every physics step (`DeformableBody.apply_springs`); the
friction is each joint's velocity motor held at zero speed with the friction as its force limit: a true stick (a
sign smoothed over a slip speed stable at the physics step would need columns of 60 g). The columns collide
neither with one another (a gap between them) nor with anything else in collision group 2.

`GripBody` builds a material as a free object the grippers squeeze: a rigid core with a grid of such columns on each
face normal to x, sliding along x (no gravity balance: it acts across the slides), its springs applied by the
object's per-step hook (sim_cell/objects/soft.py).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from sim_cell._pybullet import GRAVITY_M_S2

COLUMN_GROUP = 2  # the columns' collision group: they collide with every group but their own
MATERIALS_FILE = Path(__file__).parent / "objects" / "deformable.yaml"


class Surface(enum.Enum):
    """The shape of the top a material's columns make."""

    BLOCK = "block"  # flat (a sponge)
    SHELL = "shell"  # a bottle lying on its side: a half-cylinder across x, stiffly coupled
    PAD = "pad"  # flat with rounded edges (soft tissue)
    TUBE = "tube"  # a thin cylinder lying along y


@dataclass(frozen=True)
class GripMaterial:
    """A material at the size of an object the grippers squeeze along its x axis (`GripBody`): a rigid core and a grid
    of columns on each face normal to x; its own values, as the poke station's are sized for an 8 cm block; units SI."""

    size_m: tuple[float, float, float]  # the whole object at rest along x (the squeeze axis, columns included), y, z (m)
    columns: tuple[int, int]  # columns per face across (along y) and rows (along z)
    column_length_m: float  # each column's length along x, out of the core's face (m): longer than travel_m
    stiffness_n_m: float  # each column's spring to its rest (N/m)
    coupling_n_m: float  # the spring between neighbours across, along y (N/m) ...
    coupling_z_ratio: float  # ... and between rows, along z, as a share of it
    friction_n: float  # Coulomb friction of each column's slide (N): the hysteresis
    damping_n_s_m: float  # viscous damping of each column's slide (N s/m)
    travel_m: float  # the deepest a column goes (m): its joint's limit, where the face bottoms out
    core_mass_kg: float  # the rigid core's mass (kg); the columns' own comes on top (`grip_column_mass_kg`)
    force_limit_n: float  # the most a grip may squeeze it with (N): under the squeeze at which origami3's finger row
    # bottoms the face out, crushing it (probed with the oracle, 2026-12-21: about 3.0 to 3.8 N across the four); past
    # that the dent no longer grows, and no camera can tell a harder squeeze

    def neighbours(self) -> list[tuple[int, int, float]]:
        """Coupled pairs (i, j, stiffness N/m) on each face: each column with the next across and the next row up.
        Column index: face * (ny * nz) + row * ny + across, face 0 on -x."""
        ny, nz = self.columns
        pairs = []
        for face in range(2):
            for r in range(nz):
                for c in range(ny):
                    i = face * ny * nz + r * ny + c
                    if c + 1 < ny:
                        pairs.append((i, i + 1, self.coupling_n_m))
                    if r + 1 < nz:
                        pairs.append((i, i + ny, self.coupling_n_m * self.coupling_z_ratio))
        return pairs

    def stiffest_n_m(self) -> float:
        """The stiffest mode of a face's columns (N/m): the spring to rest and the neighbours' grid Laplacian's largest
        eigenvalue, 2 + 2 cos(pi / n) per direction."""
        ny, nz = self.columns
        lam = [2.0 + 2.0 * np.cos(np.pi / n) if n > 1 else 0.0 for n in (ny, nz)]
        return self.stiffness_n_m + self.coupling_n_m * (lam[0] + self.coupling_z_ratio * lam[1])


@dataclass(frozen=True)
class Material:
    """A deformable material as the columns model it; units SI."""

    name: str
    surface: Surface
    size_m: tuple[float, float, float]  # footprint along x and y, and height of the top above the base (m)
    columns: tuple[int, int]  # columns along x and y
    stiffness_n_m: float  # each column's spring to its rest (N/m)
    coupling_n_m: float  # the spring between neighbours along x (N/m) ...
    coupling_y_ratio: float  # ... and along y, as a share of it (a tube: stiffer along its axis)
    friction_n: float  # Coulomb friction of each column's slide (N): the hysteresis
    damping_n_s_m: float  # viscous damping of each column's slide (N s/m)
    travel_m: float  # the deepest a column goes (m)
    rgba: tuple[float, float, float, float]  # colour of the columns
    stripe_rgba: tuple[float, float, float, float]  # every other row's colour: the surface's texture
    force_limit_n: float  # the most a grip or a press may put on it (N)
    grip: GripMaterial | None = None  # the material as an object the grippers squeeze (`GripBody`); None: poke only

    def column_xy(self) -> np.ndarray:
        """Column centres (nx*ny, 2) relative to the footprint's centre (m), row-major in y."""
        nx, ny = self.columns
        xs = (np.arange(nx) - (nx - 1) / 2.0) * self.size_m[0] / nx
        ys = (np.arange(ny) - (ny - 1) / 2.0) * self.size_m[1] / ny
        return np.array([(x, y) for y in ys for x in xs])

    def top_height(self, xy: np.ndarray) -> np.ndarray:
        """Each column's top above the base (m) at its centre: the surface's shape."""
        h, half_x = self.size_m[2], self.size_m[0] / 2.0
        u = np.clip(np.abs(xy[:, 0]) / half_x, 0.0, 1.0)
        if self.surface in (Surface.SHELL, Surface.TUBE):
            return h * (0.35 + 0.65 * np.sqrt(1.0 - u**2))  # a lying cylinder's cross-section (its sides cut)
        if self.surface is Surface.PAD:
            v = np.clip(np.abs(xy[:, 1]) / (self.size_m[1] / 2.0), 0.0, 1.0)
            edge = np.maximum(u, v)
            return h * np.where(edge < 0.6, 1.0, 1.0 - 0.5 * ((edge - 0.6) / 0.4) ** 2)
        return np.full(len(xy), h)

    def neighbours(self) -> list[tuple[int, int, float]]:
        """Coupled pairs (i, j, stiffness N/m): each column with the next along x and along y."""
        nx, ny = self.columns
        pairs = []
        for r in range(ny):
            for c in range(nx):
                i = r * nx + c
                if c + 1 < nx:
                    pairs.append((i, i + 1, self.coupling_n_m))
                if r + 1 < ny:
                    pairs.append((i, i + nx, self.coupling_n_m * self.coupling_y_ratio))
        return pairs


def load_materials(path: Path = MATERIALS_FILE) -> dict[str, Material]:
    """The registered deformable materials, by name, from their data file."""
    entries = yaml.safe_load(path.read_text())["materials"]
    out = {}
    for e in entries:
        fields = dict(e) | {"surface": Surface(e["surface"])}
        for key in ("size_m", "columns", "rgba", "stripe_rgba"):
            fields[key] = tuple(fields[key])
        if "grip" in e:
            grip = dict(e["grip"])
            for key in ("size_m", "columns"):
                grip[key] = tuple(grip[key])
            fields["grip"] = GripMaterial(**grip)
        out[e["name"]] = Material(**fields)
    return out


MATERIALS: dict[str, Material] = load_materials()


def column_mass_kg(m: Material, dt_s: float) -> float:
    """A column's mass: light, but heavy enough that its explicitly applied springs stay stable at the physics step
    (the stiffest mode's omega * dt at most 0.5)."""
    kmax = m.stiffness_n_m + 2.0 * m.coupling_n_m * (1.0 + m.coupling_y_ratio)
    return float(max(0.002, kmax * (dt_s / 0.5) ** 2))


class DeformableBody:
    """One material built in a PyBullet client: a fixed base and a column on a prismatic joint per surface cell."""

    def __init__(self, pb: Any, client: int, material: Material, base_xyz: tuple[float, float, float],
                 dt_s: float) -> None:
        self.material, self._pb, self._client = material, pb, client
        self._xy = material.column_xy()
        self._tops = material.top_height(self._xy)
        self.mass_kg = column_mass_kg(material, dt_s)
        self.body = self._build(base_xyz)
        self.joints = list(range(len(self._xy)))
        self._pairs = material.neighbours()
        for j in [-1, *self.joints]:
            pb.setCollisionFilterGroupMask(self.body, j, COLUMN_GROUP, 0xFFFF ^ COLUMN_GROUP, physicsClientId=client)
        pb.setJointMotorControlArray(self.body, self.joints, pb.VELOCITY_CONTROL, targetVelocities=[0.0] * len(self.joints),
                                     forces=[material.friction_n] * len(self.joints), physicsClientId=client)  # the stick

    def _build(self, base_xyz: tuple[float, float, float]) -> int:
        pb, c, m = self._pb, self._client, self.material
        nx, ny = m.columns
        half = (m.size_m[0] / nx / 2.0 * 0.96, m.size_m[1] / ny / 2.0 * 0.96)  # a gap between columns
        base_half = (m.size_m[0] / 2.0 + 0.004, m.size_m[1] / 2.0 + 0.004, 0.004)
        base_col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=base_half, physicsClientId=c)
        base_vis = pb.createVisualShape(pb.GEOM_BOX, halfExtents=base_half, rgbaColor=(0.25, 0.25, 0.28, 1),
                                        physicsClientId=c)
        cols, vis, pos = [], [], []
        for i, ((x, y), top) in enumerate(zip(self._xy, self._tops, strict=True)):
            h = top / 2.0
            cols.append(pb.createCollisionShape(pb.GEOM_BOX, halfExtents=(half[0], half[1], h), physicsClientId=c))
            rgba = m.stripe_rgba if (i // nx) % 2 else m.rgba
            vis.append(pb.createVisualShape(pb.GEOM_BOX, halfExtents=(half[0], half[1], h), rgbaColor=rgba,
                                            physicsClientId=c))
            pos.append((x, y, base_half[2] + h))
        n = len(cols)
        return pb.createMultiBody(
            baseMass=0.0, baseCollisionShapeIndex=base_col, baseVisualShapeIndex=base_vis,
            basePosition=(base_xyz[0], base_xyz[1], base_xyz[2] + base_half[2]),
            linkMasses=[self.mass_kg] * n, linkCollisionShapeIndices=cols, linkVisualShapeIndices=vis,
            linkPositions=pos, linkOrientations=[(0, 0, 0, 1)] * n, linkInertialFramePositions=[(0, 0, 0)] * n,
            linkInertialFrameOrientations=[(0, 0, 0, 1)] * n, linkParentIndices=[0] * n,
            linkJointTypes=[pb.JOINT_PRISMATIC] * n, linkJointAxis=[(0, 0, 1)] * n, physicsClientId=c)

    def apply_springs(self) -> None:
        """The springs' and the damping's forces on every column for the next physics step (gravity balanced)."""
        z, v = self.state()
        m = self.material
        f = spring_forces(z, v, m.stiffness_n_m, m.damping_n_s_m, self._pairs, self.mass_kg * GRAVITY_M_S2)
        self._pb.setJointMotorControlArray(self.body, self.joints, self._pb.TORQUE_CONTROL, forces=f.tolist(),
                                           physicsClientId=self._client)

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        """Each column's depth (m, negative when pressed) and its speed (m/s)."""
        states = self._pb.getJointStates(self.body, self.joints, physicsClientId=self._client)
        return np.array([s[0] for s in states]), np.array([s[1] for s in states])

    def top_z(self, base_z: float) -> float:
        """The highest rest top (m, world) of the material set on a base at base_z."""
        return float(base_z + 0.008 + self._tops.max())


def spring_forces(z: np.ndarray, v: np.ndarray, stiffness_n_m: float, damping_n_s_m: float,
                  pairs: list[tuple[int, int, float]], bias_n: float) -> np.ndarray:
    """Each column's spring to rest, damping, a constant bias (the poke body's gravity balance) and its neighbours'
    pulls (N), from the columns' depths z (m) and speeds v (m/s)."""
    f = -stiffness_n_m * z - damping_n_s_m * v + bias_n
    for i, j, k in pairs:
        pull = k * (z[j] - z[i])
        f[i] += pull
        f[j] -= pull
    return f


GRIP_DT_S = 1.0 / 240.0  # the grasp cell's physics step, which a grip body's columns are sized to be stable at (s)
GRIP_STABILITY_MARGIN = 2.5  # margin on the explicit springs' stability bound: at 1.5 a column pressed by a pad
# between its neighbours blew up (the contact takes part of the column's mass), at 2.0 none did


def grip_column_mass_kg(g: GripMaterial, dt_s: float = GRIP_DT_S) -> float:
    """A grip body's column mass (kg): the least that keeps the explicitly applied springs and damping stable at the
    physics step (h^2 k_max / m + 2 h c / m < 4, with a margin; the core is far heavier, so a column's own mass is
    what its fastest mode moves)."""
    needed = (dt_s**2 * g.stiffest_n_m() + 2.0 * dt_s * g.damping_n_s_m) / 4.0
    return float(max(0.001, GRIP_STABILITY_MARGIN * needed))


def grip_mass_kg(g: GripMaterial) -> float:
    """The whole grip body's mass (kg): the core and both faces' columns."""
    ny, nz = g.columns
    return g.core_mass_kg + 2 * ny * nz * grip_column_mass_kg(g)


def grip_layout(g: GripMaterial) -> tuple[np.ndarray, np.ndarray, tuple[float, float, float]]:
    """The columns' rest centres (n, 3) and joint axes (n, 3) in the core's frame (m), and the core's half extents (m).
    A column's inner end rests on the core's face; a row of 2 mm is left bare under the lowest columns, so that the
    core stands on the table and the columns slide free of it."""
    ny, nz = g.columns
    half_x, half_y, half_z = g.size_m[0] / 2.0 - g.column_length_m, g.size_m[1] / 2.0, g.size_m[2] / 2.0
    lift = 0.002
    ys = (np.arange(ny) - (ny - 1) / 2.0) * g.size_m[1] / ny
    zs = -half_z + lift + (np.arange(nz) + 0.5) * (g.size_m[2] - lift) / nz
    centres, axes = [], []
    for sign in (-1.0, 1.0):
        for z in zs:
            for y in ys:
                centres.append((sign * (half_x + g.column_length_m / 2.0), y, z))
                axes.append((sign, 0.0, 0.0))  # outwards: a positive position stands out, a press is negative
    return np.array(centres), np.array(axes), (half_x, half_y, half_z)


def build_grip_body(pb: Any, m: Material) -> int:
    """A material as a free object the grippers squeeze (pb bound to its client): the core and its columns, each
    column's slide limited to the material's travel and held by its friction (the stick); the springs are the
    stepper's (`GripBody`). Returns the body id."""
    g = m.grip
    if g is None:
        raise ValueError(f"material {m.name!r} has no grip block")
    centres, axes, core_half = grip_layout(g)
    ny, nz = g.columns
    col_half = (g.column_length_m / 2.0, g.size_m[1] / ny / 2.0 * 0.96, (g.size_m[2] - 0.002) / nz / 2.0 * 0.96)
    col_shape = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=col_half)
    looks = [pb.createVisualShape(pb.GEOM_BOX, halfExtents=col_half, rgbaColor=rgba) for rgba in (m.rgba, m.stripe_rgba)]
    core_rgba = tuple(0.8 * v for v in m.rgba[:3]) + (1.0,)  # the core a shade darker than its columns
    n = len(centres)
    body = pb.createMultiBody(
        baseMass=g.core_mass_kg, baseCollisionShapeIndex=pb.createCollisionShape(pb.GEOM_BOX, halfExtents=core_half),
        baseVisualShapeIndex=pb.createVisualShape(pb.GEOM_BOX, halfExtents=core_half, rgbaColor=core_rgba),
        linkMasses=[grip_column_mass_kg(g)] * n, linkCollisionShapeIndices=[col_shape] * n,
        linkVisualShapeIndices=[looks[(i // ny) % 2] for i in range(n)],  # every other row striped: the texture
        linkPositions=centres.tolist(), linkOrientations=[(0, 0, 0, 1)] * n,
        linkInertialFramePositions=[(0, 0, 0)] * n, linkInertialFrameOrientations=[(0, 0, 0, 1)] * n,
        linkParentIndices=[0] * n, linkJointTypes=[pb.JOINT_PRISMATIC] * n, linkJointAxis=axes.tolist())
    for j in range(n):
        pb.changeDynamics(body, j, jointLowerLimit=-g.travel_m, jointUpperLimit=0.0005)  # alone: with another
        # field in the same call PyBullet drops the limits
    pb.setJointMotorControlArray(body, list(range(n)), pb.VELOCITY_CONTROL, targetVelocities=[0.0] * n,
                                 forces=[g.friction_n] * n)  # the stick
    return body


class GripBody:
    """The springs of a grip body (`build_grip_body`), applied every physics step: the object's own step hook."""

    def __init__(self, pb: Any, body: int, material: Material) -> None:
        if material.grip is None:
            raise ValueError(f"material {material.name!r} has no grip block")
        self.grip, self.body, self._pb = material.grip, body, pb
        self.joints = list(range(pb.getNumJoints(body)))
        self._pairs = self.grip.neighbours()

    def on_step(self, h_s: float) -> None:  # noqa: ARG002 - the springs need no step: their mass is sized for it
        """The springs' and the damping's forces on every column for the next physics step (no gravity balance: it
        acts across the slides)."""
        z, v = self.state()
        f = spring_forces(z, v, self.grip.stiffness_n_m, self.grip.damping_n_s_m, self._pairs, 0.0)
        self._pb.setJointMotorControlArray(self.body, self.joints, self._pb.TORQUE_CONTROL, forces=f.tolist())

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        """Each column's depth (m, negative when pressed in) and its speed (m/s), face 0 (-x) first."""
        states = self._pb.getJointStates(self.body, self.joints)
        return np.array([s[0] for s in states]), np.array([s[1] for s in states])

    def spring_push_n(self) -> tuple[float, float]:
        """Each face's springs' push outwards (N) at the columns' depths now: what presses a face in, at rest."""
        z, _ = self.state()
        half = len(z) // 2
        k = self.grip.stiffness_n_m
        return float(-k * z[:half].sum()), float(-k * z[half:].sum())  # the neighbours' pulls cancel within a face
