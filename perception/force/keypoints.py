"""Joint keypoints in the wrist image: projection of the cell's markers into pixels."""

from __future__ import annotations

import numpy as np

from sim_cell.interface import CameraFrame


def quat_matrix(q: tuple[float, float, float, float]) -> np.ndarray:
    """3x3 rotation of an (x, y, z, w) quaternion."""
    x, y, z, w = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def project(points_m: np.ndarray, frame: CameraFrame) -> np.ndarray:
    """Pixel coordinates (u right, v down) of world points (..., 3) in m; returns (..., 2) px."""
    rot = quat_matrix(frame.pose.orientation)
    cam = (np.asarray(points_m, float) - np.array(frame.pose.position)) @ rot  # rows: R^T (p - eye)
    uv = cam[..., :2] / cam[..., 2:3]
    k = frame.intrinsics
    return np.stack([k[0, 0] * uv[..., 0] + k[0, 2], k[1, 1] * uv[..., 1] + k[1, 2]], axis=-1)
