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
        f = -m.stiffness_n_m * z - m.damping_n_s_m * v + self.mass_kg * GRAVITY_M_S2
        for i, j, k in self._pairs:
            pull = k * (z[j] - z[i])
            f[i] += pull
            f[j] -= pull
        self._pb.setJointMotorControlArray(self.body, self.joints, self._pb.TORQUE_CONTROL, forces=f.tolist(),
                                           physicsClientId=self._client)

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        """Each column's depth (m, negative when pressed) and its speed (m/s)."""
        states = self._pb.getJointStates(self.body, self.joints, physicsClientId=self._client)
        return np.array([s[0] for s in states]), np.array([s[1] for s in states])

    def top_z(self, base_z: float) -> float:
        """The highest rest top (m, world) of the material set on a base at base_z."""
        return float(base_z + 0.008 + self._tops.max())
