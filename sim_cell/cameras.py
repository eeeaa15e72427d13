"""The wrist and overhead cameras, rendered with PyBullet's TinyRenderer."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated, Any

import numpy as np

from sim_cell.bounds import Bounds, Hertz, Length, Pixels
from sim_cell.interface import CameraFrame, Pose

FieldOfView = Annotated[float, Bounds(1.0, 170.0)]  # a pinhole camera's vertical field of view (deg)


@dataclass(frozen=True)
class CameraConfig:
    """A pinhole camera's image size, field of view and rate."""

    width: Pixels = 128  # (px)
    height: Pixels = 128  # (px)
    fov_deg: FieldOfView = 60.0  # vertical field of view (deg)
    near_m: Length = 0.02  # (m)
    far_m: Length = 2.0  # (m)
    rate_hz: Hertz = 30.0  # frames per second of sim time
    depth: bool = False  # also return a depth image


@dataclass(frozen=True)
class Light:
    """TinyRenderer's lamp (the cell's cameras leave it at PyBullet's default; the poke station sets its own)."""

    direction: tuple[float, float, float] = (0.2, -0.4, 1.0)  # towards the lamp (world)
    colour: tuple[float, float, float] = (1.0, 1.0, 1.0)
    ambient: float = 0.6  # share of the colour lit everywhere
    diffuse: float = 0.35  # share lit by the lamp's angle
    specular: float = 0.05  # share of the highlights

    def options(self) -> dict[str, Any]:
        """The lamp as `getCameraImage`'s keyword arguments."""
        return {"lightDirection": list(self.direction), "lightColor": list(self.colour),
                "lightAmbientCoeff": self.ambient, "lightDiffuseCoeff": self.diffuse,
                "lightSpecularCoeff": self.specular}


def intrinsics(config: CameraConfig) -> np.ndarray:
    """3x3 pinhole matrix (px) for the config's size and vertical field of view."""
    f = config.height / (2.0 * np.tan(np.radians(config.fov_deg) / 2.0))
    return np.array([[f, 0.0, config.width / 2.0], [0.0, f, config.height / 2.0], [0.0, 0.0, 1.0]])


def render(
    pb: Any, client: int, config: CameraConfig, eye: np.ndarray, target: np.ndarray, up: np.ndarray, stamp_s: float,
    light: Light | None = None,
) -> CameraFrame:
    """Render one frame from eye looking at target (world, m), under a lamp of its own if one is given."""
    view, proj = _matrices(pb, client, config, eye, target, up)
    _, _, rgba, depth_buf, _ = pb.getCameraImage(
        config.width,
        config.height,
        view,
        proj,
        shadow=0,
        renderer=pb.ER_TINY_RENDERER,
        flags=pb.ER_NO_SEGMENTATION_MASK,
        physicsClientId=client,
        **(light.options() if light is not None else {}),
    )
    rgb = np.asarray(rgba, dtype=np.uint8).reshape(config.height, config.width, 4)[:, :, :3].copy()
    depth = None
    if config.depth:
        z = np.asarray(depth_buf, dtype=np.float32).reshape(config.height, config.width)
        n, f = config.near_m, config.far_m
        depth = (f * n / (f - (f - n) * z)).astype(np.float32)
    return CameraFrame(rgb=rgb, depth=depth, stamp_s=stamp_s, pose=_camera_pose(eye, target, up), intrinsics=intrinsics(config))


def segmentation(
    pb: Any, client: int, config: CameraConfig, eye: np.ndarray, target: np.ndarray, up: np.ndarray
) -> np.ndarray:
    """The body id seen at each pixel (H, W) of the same view as `render` (-1 where nothing is)."""
    view, proj = _matrices(pb, client, config, eye, target, up)
    seg = pb.getCameraImage(config.width, config.height, view, proj, shadow=0, renderer=pb.ER_TINY_RENDERER,
                            physicsClientId=client)[4]
    return np.asarray(seg).reshape(config.height, config.width)


def _matrices(pb: Any, client: int, config: CameraConfig, eye: np.ndarray, target: np.ndarray,
              up: np.ndarray) -> tuple[tuple, tuple]:
    """pybullet's view and projection matrices of a camera at eye looking at target."""
    view = pb.computeViewMatrix(eye.tolist(), target.tolist(), up.tolist(), physicsClientId=client)
    proj = pb.computeProjectionMatrixFOV(
        config.fov_deg, config.width / config.height, config.near_m, config.far_m, physicsClientId=client
    )
    return view, proj


def _camera_pose(eye: np.ndarray, target: np.ndarray, up: np.ndarray) -> Pose:
    """Camera pose with +z along the view direction, +y down the image (OpenCV convention)."""
    z = target - eye
    z = z / np.linalg.norm(z)
    x = np.cross(z, up)
    x = x / np.linalg.norm(x)
    y = np.cross(z, x)
    return Pose(tuple(eye.tolist()), _quat_from_matrix(np.stack([x, y, z], axis=1)))


def _quat_from_matrix(m: np.ndarray) -> tuple[float, float, float, float]:
    """(x, y, z, w) quaternion of a rotation matrix."""
    w = np.sqrt(max(0.0, 1.0 + m[0, 0] + m[1, 1] + m[2, 2])) / 2.0
    x = np.copysign(np.sqrt(max(0.0, 1.0 + m[0, 0] - m[1, 1] - m[2, 2])) / 2.0, m[2, 1] - m[1, 2])
    y = np.copysign(np.sqrt(max(0.0, 1.0 - m[0, 0] + m[1, 1] - m[2, 2])) / 2.0, m[0, 2] - m[2, 0])
    z = np.copysign(np.sqrt(max(0.0, 1.0 - m[0, 0] - m[1, 1] + m[2, 2])) / 2.0, m[1, 0] - m[0, 1])
    return (float(x), float(y), float(z), float(w))
