"""The poke station of seed 002's Fig. 2: a rod on a load cell, driven by a translation stage along its axis into a
deformable material, watched by a fixed camera.

One set is four touches, each to its own depth at its own speeds (the seed's "arbitrary length of motion"); at each
camera frame the station records the image, the load cell's force (the truth that labels the data: the mean over the
frame's physics steps of the rod's contact force along its axis), the stage's travel, and whether it is pressing
in. Variations (the seed's section 4.3): the light changed (a dimmer lamp from the side), or the rod posed 5 degrees
off the vertical, moving along its own axis.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

import numpy as np

from sim_cell._pybullet import GRAVITY_M_S2, pb
from sim_cell.bounds import Hertz
from sim_cell.cameras import CameraConfig, Light, render
from sim_cell.deformable import COLUMN_GROUP, DeformableBody, Material


class Variation(enum.Enum):
    """The seed's three conditions (its Table 7)."""

    NORMAL = "normal"
    LIGHT = "light"  # the lamp dimmed and moved to the side
    POSE = "pose"  # the rod and its stage tilted 5 degrees


LIGHTS = {Variation.NORMAL: Light(), Variation.POSE: Light(),
          Variation.LIGHT: Light(direction=(-0.9, 0.2, 0.45), colour=(0.85, 0.82, 0.75), ambient=0.3, diffuse=0.45)}


@dataclass(frozen=True)
class PokeConfig:
    """The station: its physics rate, camera, rod and stage."""

    physics_hz: Hertz = 240.0  # physics steps per second (the columns' springs are applied every step)
    solver_iterations: int = 15  # the constraint solver's (the columns' sticks and the rod's contact)
    camera: CameraConfig = field(default_factory=lambda: CameraConfig(width=128, height=128, fov_deg=40.0,
                                                                      near_m=0.02, far_m=1.0, rate_hz=60.0))
    camera_offset_m: tuple[float, float, float] = (0.0, -0.13, 0.11)  # the camera from the poke point (m)
    tip_radius_m: float = 0.008  # the rod's round tip (m)
    rod_radius_m: float = 0.004  # (m)
    rod_length_m: float = 0.07  # (m)
    gap_m: float = 0.006  # the tip's start above the surface (m)
    tilt_deg: float = 5.0  # the rod's pose off the vertical in the POSE variation (deg)
    stage_force_n: float = 60.0  # the stage motor's force limit (N)
    pause_s: float = 0.25  # rest between touches (s)


DEFAULT_POKE = PokeConfig()


@dataclass(frozen=True)
class Touch:
    """One press: how deep beyond the surface, how fast in and out, how long held."""

    depth_m: float  # (m) beyond the rest surface
    speed_in_m_s: float  # mean stage speed pressing in (m/s)
    speed_out_m_s: float  # mean stage speed backing out (m/s)
    dwell_s: float  # held at the depth (s)


def random_touches(material: Material, rng: np.random.Generator, n: int = 4) -> list[Touch]:
    """n touches of a set: depths from 0.2 to 0.8 of the material's travel, mean speeds 8 to 30 mm/s in and out (a set
    of four lasts 5 to 7 s: the seed's sets are about 470 frames)."""
    return [Touch(depth_m=float(rng.uniform(0.2, 0.8) * material.travel_m), speed_in_m_s=float(rng.uniform(0.008, 0.03)),
                  speed_out_m_s=float(rng.uniform(0.008, 0.03)), dwell_s=float(rng.uniform(0.0, 0.3)))
            for _ in range(n)]


@dataclass(frozen=True)
class PokeRecord:
    """One set of touches, a row per camera frame."""

    rgb: np.ndarray  # (N, H, W, 3) uint8
    force_n: np.ndarray  # (N,) float32: the load cell (truth), the rod's push along its axis
    stage_m: np.ndarray  # (N,) float32: the stage's travel from its start, along the rod (m)
    stamp_s: np.ndarray  # (N,) float32
    touch: np.ndarray  # (N,) int8: the touch under way (0 to 3), -1 at rest between touches
    loading: np.ndarray  # (N,) bool: the stage pressing in


def stage_path(touches: list[Touch], surface_m: float, dt_s: float, pause_s: float) -> tuple[np.ndarray, np.ndarray]:
    """The stage's travel at every physics step (m, along the rod, positive in), and the touch each step is in.

    surface_m: the travel at which the tip meets the rest surface. Each leg is a cosine ramp (smooth at its ends)."""
    legs: list[tuple[float, float, float, int]] = [(0.0, 0.0, pause_s, -1)]  # (from, to, duration, touch)
    for k, t in enumerate(touches):
        deep = surface_m + t.depth_m
        legs += [(0.0, deep, deep / t.speed_in_m_s, k), (deep, deep, t.dwell_s, k),
                 (deep, 0.0, deep / t.speed_out_m_s, k), (0.0, 0.0, pause_s, -1)]
    path, which = [], []
    for a, b, dur, k in legs:
        n = max(1, int(round(dur / dt_s)))
        tau = np.arange(1, n + 1) / n
        path.append(a + (b - a) * (1.0 - np.cos(np.pi * tau)) / 2.0)
        which.append(np.full(n, k, dtype=np.int8))
    return np.concatenate(path), np.concatenate(which)


class PokeStation:
    """A material on a table, the rod on its stage above it, and the camera; a PyBullet client of its own."""

    def __init__(self, material: Material, variation: Variation = Variation.NORMAL,
                 config: PokeConfig = DEFAULT_POKE, offset_xy_m: tuple[float, float] = (0.0, 0.0)) -> None:
        self.config, self.material, self.variation = config, material, variation
        self.client = pb.connect(pb.DIRECT)
        self.dt_s = 1.0 / config.physics_hz
        pb.setGravity(0, 0, -GRAVITY_M_S2, physicsClientId=self.client)
        pb.setPhysicsEngineParameter(fixedTimeStep=self.dt_s, numSolverIterations=config.solver_iterations,
                                     physicsClientId=self.client)
        self._table()
        self.body = DeformableBody(pb, self.client, material, (0.0, 0.0, 0.0), self.dt_s)
        tilt = np.radians(config.tilt_deg if variation is Variation.POSE else 0.0)
        self.axis = np.array([0.0, np.sin(tilt), -np.cos(tilt)])  # the rod's direction of pressing (world)
        self.poke_point = np.array([offset_xy_m[0], offset_xy_m[1], self.body.top_z(0.0)])
        self._rod()

    def _table(self) -> None:
        c = self.client
        half = (0.2, 0.2, 0.01)
        col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half, physicsClientId=c)
        vis = pb.createVisualShape(pb.GEOM_BOX, halfExtents=half, rgbaColor=(0.32, 0.34, 0.36, 1), physicsClientId=c)
        table = pb.createMultiBody(0.0, col, vis, basePosition=(0, 0, -0.01), physicsClientId=c)
        pb.setCollisionFilterGroupMask(table, -1, COLUMN_GROUP, 0, physicsClientId=c)  # the material stands on its base

    def _rod(self) -> None:
        """The rod: a prismatic link on a fixed stage mount above the poke point, its tip `gap_m` off the surface."""
        c, cfg = self.client, self.config
        half_len = cfg.rod_length_m / 2.0
        shapes = dict(shapeTypes=[pb.GEOM_CYLINDER, pb.GEOM_SPHERE], radii=[cfg.rod_radius_m, cfg.tip_radius_m],
                      lengths=[cfg.rod_length_m, 0.0], collisionFramePositions=[(0, 0, half_len), (0, 0, 0)])
        col = pb.createCollisionShapeArray(**shapes, physicsClientId=c)
        vis = pb.createVisualShapeArray(shapeTypes=shapes["shapeTypes"], radii=shapes["radii"], lengths=shapes["lengths"],
                                        visualFramePositions=shapes["collisionFramePositions"],
                                        rgbaColors=[(0.75, 0.75, 0.78, 1), (0.6, 0.6, 0.62, 1)], physicsClientId=c)
        tip_start = self.poke_point - self.axis * (cfg.gap_m + cfg.tip_radius_m)
        up = -self.axis
        orn = pb.getQuaternionFromAxisAngle((1, 0, 0), -np.arctan2(up[1], up[2]))
        self.rod = pb.createMultiBody(
            baseMass=0.0, basePosition=tip_start.tolist(), baseOrientation=orn,
            linkMasses=[0.05], linkCollisionShapeIndices=[col], linkVisualShapeIndices=[vis],
            linkPositions=[(0, 0, 0)], linkOrientations=[(0, 0, 0, 1)], linkInertialFramePositions=[(0, 0, half_len)],
            linkInertialFrameOrientations=[(0, 0, 0, 1)], linkParentIndices=[0], linkJointTypes=[pb.JOINT_PRISMATIC],
            linkJointAxis=[(0, 0, -1)], physicsClientId=c)  # joint position: the stage's travel along the rod, in
        pb.changeDynamics(self.rod, 0, lateralFriction=0.3, physicsClientId=c)

    def run(self, touches: list[Touch]) -> PokeRecord:
        """Run a set of touches; one row per camera frame."""
        cfg, c = self.config, self.client
        path, which = stage_path(touches, cfg.gap_m, self.dt_s, cfg.pause_s)
        per_frame = max(1, int(round(cfg.physics_hz / cfg.camera.rate_hz)))
        rows: dict[str, list] = {k: [] for k in ("rgb", "force_n", "stage_m", "stamp_s", "touch", "loading")}
        push = 0.0
        for i, q in enumerate(path):
            qd = (path[i] - path[i - 1]) / self.dt_s if i else 0.0
            pb.setJointMotorControl2(self.rod, 0, pb.POSITION_CONTROL, targetPosition=float(q), targetVelocity=float(qd),
                                     force=cfg.stage_force_n, positionGain=0.5, velocityGain=1.0, physicsClientId=c)
            self.body.apply_springs()
            self.step()
            push += self.load_cell()
            if (i + 1) % per_frame == 0:
                rows["rgb"].append(self.render())
                rows["force_n"].append(push / per_frame)
                rows["stage_m"].append(q)
                rows["stamp_s"].append((i + 1) * self.dt_s)
                rows["touch"].append(which[i])
                rows["loading"].append(qd > 1e-5)
                push = 0.0
        types = {"rgb": np.uint8, "force_n": np.float32, "stage_m": np.float32, "stamp_s": np.float32,
                 "touch": np.int8, "loading": bool}
        return PokeRecord(**{k: np.asarray(v, dtype=types[k]) for k, v in rows.items()})

    def step(self) -> None:
        """One physics step (the caller applies the columns' springs first)."""
        pb.stepSimulation(physicsClientId=self.client)

    def load_cell(self) -> float:
        """The material's push on the rod along its axis (N): the load cell between the rod and the stage."""
        # truth: the load cell labels the data and judges; no estimator reads it
        total = 0.0
        for cp in pb.getContactPoints(bodyA=self.rod, bodyB=self.body.body, physicsClientId=self.client):
            total += cp[9] * float(np.dot(cp[7], -self.axis))  # normal on the rod's side, from the material
        return max(total, 0.0)

    def render(self) -> np.ndarray:
        """The fixed camera's image (H, W, 3) uint8, under the variation's lamp."""
        eye = self.poke_point + np.asarray(self.config.camera_offset_m)
        return render(pb, self.client, self.config.camera, eye, self.poke_point + [0.0, 0.0, -0.004],
                      np.array([0.0, 0.0, 1.0]), 0.0, LIGHTS[self.variation]).rgb

    def close(self) -> None:
        if self.client is not None and pb.isConnected(self.client):
            pb.disconnect(self.client)
        self.client = None

    def __enter__(self) -> PokeStation:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
