"""Joint keypoints in the wrist image: projection of the cell's markers into pixels, and whether a marker shows where
the joint network puts it."""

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


def sink_rate_px_m(frame: CameraFrame, point_m: np.ndarray) -> float:
    """How fast a point at point_m (world, m) moves down the frame's image as it sinks straight down (px per m);
    0 where it does not move down it (a camera looking straight down on it) or is not in front of the camera."""
    p = np.asarray(point_m, float)
    step_m = 1e-3  # a millimetre's sink: the projection is all but linear over it
    depth_m = (p - np.array(frame.pose.position)) @ quat_matrix(frame.pose.orientation)[:, 2]
    if not depth_m > step_m:
        return 0.0
    v = project(np.stack([p, p - np.array([0.0, 0.0, step_m])]), frame)[:, 1]
    return max(float(v[1] - v[0]) / step_m, 0.0)


MARKER_WINDOW_PX = 3  # a marker is looked for this far (px) around its keypoint, either way
MARKER_CHROMA = 0.12  # a pixel shows a marker when its chromaticity, r, g, b over their sum, is this close to the
# marker's (exposure cancels in it) ...
MARKER_SATURATION = 0.4  # ... and it is this saturated, (max - min) / max: the markers are vivid, a hand or a grey
# cover is not. A marker's own colour, under the camera's noise and exposure, sits within 0.01 of it; the markers'
# colours are 0.18 or more apart in chromaticity (tests/sim_cell/test_origami.py)


def markers_seen(rgb: np.ndarray, keypoints_uv: np.ndarray, marker_rgb: np.ndarray) -> np.ndarray:
    """Which markers (K,) bool show their colour where the joint network put them: rgb (H, W, 3) uint8, keypoints_uv
    (K, 2) fractions of the width and height, marker_rgb (K, 3) their colours by design (fractions). An occluded
    marker does not: the network's heat map still puts its keypoint somewhere, on whatever covers it."""
    h, w = rgb.shape[:2]
    ref = np.asarray(marker_rgb, float)
    ref = ref / np.maximum(ref.sum(axis=1, keepdims=True), 1e-9)
    seen = np.zeros(len(ref), bool)
    r = MARKER_WINDOW_PX
    for k, (u, v) in enumerate(np.asarray(keypoints_uv, float).reshape(-1, 2)):
        if not (np.isfinite(u) and np.isfinite(v)):
            continue
        x, y = int(round(u * w)), int(round(v * h))
        win = rgb[max(0, y - r):max(0, y + r + 1), max(0, x - r):max(0, x + r + 1)].reshape(-1, 3).astype(float) + 1.0
        if not len(win):
            continue
        chroma = win / win.sum(axis=1, keepdims=True)
        vivid = (win.max(axis=1) - win.min(axis=1)) / win.max(axis=1) >= MARKER_SATURATION
        seen[k] = bool((vivid & (np.linalg.norm(chroma - ref[k], axis=1) < MARKER_CHROMA)).any())
    return seen
