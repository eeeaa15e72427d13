"""Search over oriented rectangles, the centroid baseline, and the choice of gripper.

The planner scores every candidate rectangle of an overhead RGB-D frame (centres on a 3-pixel
grid over the object's pixels, 8 orientations, 3 sizes per gripper) with each gripper's
ranker, turns each gripper's best score into a calibrated probability of success (Platt
scaling on held-out training images), and picks the gripper and grasp with the higher one.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import cv2
import numpy as np

from perception.force.keypoints import quat_matrix
from perception.grasp.features import (
    OBJECT_MIN_HEIGHT_M,
    LinearScorer,
    PixelFeatures,
    RectangleFeatures,
    pixel_features,
    point_cloud,
)
from perception.grasp.ranker import RankModel
from perception.grasp.rect import GraspRect, table_rects
from sim_cell.interface import CameraFrame, TopGrasp

ANGLES_RAD = tuple(float(a) for a in np.radians(np.arange(-90.0, 90.0, 22.5)))  # 8 orientations
STRIDE_PX = 3  # candidate centre grid (px)
# Rectangle sizes (width, height) in px of the planner's 128 x 128 overhead image (about 2.8 mm/px):
# the jamming head is 76 mm (27 px) wide; the parallel jaws open to 85 mm (30 px) and are 22 mm (8 px) wide.
GRIPPER_RECTS: dict[str, tuple[tuple[float, float], ...]] = {
    "jamming": ((14.0, 14.0), (20.0, 14.0), (26.0, 26.0)),
    "parallel": ((16.0, 8.0), (22.0, 8.0), (28.0, 8.0)),
}
TABLE_RGB = (237, 237, 237)  # the white table as the overhead camera sees it: the background model
OBJECT_COLOUR_DELTA = 40  # background subtraction: a pixel this far from the empty table's colour (0..255 per
# channel) is the object, as is one OBJECT_MIN_HEIGHT_M above the table


@dataclass(frozen=True)
class Scene:
    """One overhead frame prepared for planning."""

    frame: CameraFrame
    pixels: PixelFeatures
    mask: np.ndarray  # (H, W) bool: the object's pixels, by background subtraction
    features: RectangleFeatures


def prepare(frame: CameraFrame, table_rgb: tuple[int, int, int], table_z_m: float = 0.0,
            max_height_m: float = np.inf, anywhere: bool = False) -> Scene:
    """Per-pixel features and the object mask of an RGB-D frame of the table; nothing higher than max_height_m
    above the table is the object (the arm passing over the cell is not).

    The FPFH map is made only where a candidate rectangle can reach (`candidate_reach`); anywhere: over the whole
    frame, for rectangles that are not candidates (a label set's)."""
    if frame.depth is None:
        raise ValueError("the planner needs a depth image")
    if not np.all(np.isfinite(frame.depth)):
        raise ValueError("the depth image has NaN or infinite values")
    points = point_cloud(frame)
    mask = object_mask(frame, points, table_rgb, table_z_m, max_height_m)
    reach = None if anywhere else candidate_reach(mask)
    pixels = pixel_features(frame, table_z_m, reach, points)
    return Scene(frame, pixels, mask, RectangleFeatures(pixels, reach))


def candidate_reach(mask: np.ndarray) -> tuple[int, int, int, int]:
    """The box (row0, row1, col0, col1) that holds every candidate rectangle of every gripper: the mask's box widened by
    the largest rectangle's half diagonal, and 2 px for the rotated maps' interpolation and the strips' rounding."""
    if not mask.any():
        return (0, 0, 0, 0)
    ys, xs = np.nonzero(mask)
    m = int(np.ceil(max(np.hypot(w, h) / 2 for sizes in GRIPPER_RECTS.values() for w, h in sizes))) + 2
    h, w = mask.shape
    return max(ys.min() - m, 0), min(ys.max() + 1 + m, h), max(xs.min() - m, 0), min(xs.max() + 1 + m, w)


def object_mask(frame: CameraFrame, points: np.ndarray, table_rgb: tuple[int, int, int],
                table_z_m: float = 0.0, max_height_m: float = np.inf) -> np.ndarray:
    """Background subtraction: pixels above the table or unlike its colour, largest blob only.

    No morphological opening: at 2.8 mm per pixel a 7 mm cable or a 9 mm pen is 2 to 3 pixels wide,
    and a 3 x 3 opening erased them (the cable's pixels went from 368 to 139)."""
    above = points[..., 2] > table_z_m + OBJECT_MIN_HEIGHT_M
    colour = np.abs(frame.rgb.astype(int) - np.array(table_rgb)).max(axis=-1) > OBJECT_COLOUR_DELTA
    below = points[..., 2] < table_z_m + max_height_m
    mask = ((above | colour) & below).astype(np.uint8)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    if n <= 1:
        return np.zeros(mask.shape, bool)
    keep = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    return labels == keep


def candidate_table(mask: np.ndarray, gripper: str, stride: int = STRIDE_PX) -> np.ndarray:
    """Every rectangle to score as a table (N, 5) (`rect.rect_table`): centres on a grid over the object's pixels,
    and per centre each angle, and per angle each size of the gripper."""
    ys, xs = np.nonzero(mask[::stride, ::stride])
    sizes = np.array(GRIPPER_RECTS[gripper], dtype=float)
    per_centre = len(ANGLES_RAD) * len(sizes)
    table = np.empty((len(xs) * per_centre, 5))
    table[:, 0] = np.repeat(xs * stride, per_centre)
    table[:, 1] = np.repeat(ys * stride, per_centre)
    table[:, 2] = np.tile(np.repeat(ANGLES_RAD, len(sizes)), len(xs))
    table[:, 3:] = np.tile(sizes, (len(xs) * len(ANGLES_RAD), 1))
    return table


def candidates(mask: np.ndarray, gripper: str, stride: int = STRIDE_PX) -> list[GraspRect]:
    """`candidate_table` as rectangles."""
    return table_rects(candidate_table(mask, gripper, stride))


def centroid_rect(mask: np.ndarray, gripper: str) -> GraspRect | None:
    """The seed's baseline: the centroid of the object's pixels, no orientation (angle 0), the gripper's middle size."""
    ys, xs = np.nonzero(mask)
    if len(xs) == 0:
        return None
    rw, rh = GRIPPER_RECTS[gripper][1]
    return GraspRect(float(xs.mean()), float(ys.mean()), 0.0, rw, rh)


@dataclass(frozen=True)
class Ranked:
    """The top rectangles of one gripper in one frame."""

    gripper: str
    rects: list[GraspRect]  # best first
    scores: np.ndarray  # each one's score w . phi
    confidence: float  # calibrated P(success) of the best
    plan_s: float  # search time (s)
    smoothed: np.ndarray = field(default_factory=lambda: np.zeros(0))  # the neighbourhood scores they were ranked by


def rank(scene: Scene, gripper: str, model: RankModel, top: int = 5) -> Ranked:
    """Score every candidate of a gripper and keep the best `top`, spread apart (non-maximum suppression).

    Candidates are picked on their score averaged over the 3 x 3 neighbouring centres (same angle and
    size; off the object counts as the lowest score): a grasp whose neighbours also score well
    survives the arm's and the calibration's few millimetres, and a lone maximum on an edge does not."""
    start = time.perf_counter()
    table = candidate_table(scene.mask, gripper)
    if not len(table):
        return Ranked(gripper, [], np.zeros(0), 0.0, time.perf_counter() - start)
    scorer = LinearScorer(scene.features, model.weights, model.bias)
    scores = scorer.score(table)
    ranking = smoothed(table[:, :2], scores, scene.mask.shape, len(GRIPPER_RECTS[gripper]))
    kept = _spread(table[:, :2], ranking, top)
    best = table_rects(table[kept])
    return Ranked(gripper, best, scores[kept], float(model.confidence(scores[kept[0]])), time.perf_counter() - start,
                  ranking[kept])


def _spread(centres: np.ndarray, ranking: np.ndarray, top: int, apart_px: float = 4.0) -> list[int]:
    """The best `top` by ranking, each more than apart_px from every better one kept (greedy non-maximum
    suppression: the best left, then every candidate near it struck out, and again). Of candidates whose rankings tie,
    the first in `candidate_table`'s order."""
    order = np.argsort(-ranking, kind="stable")
    alive = np.ones(len(order), bool)
    ordered = centres[order]
    kept: list[int] = []
    while len(kept) < top and alive.any():
        first = int(np.argmax(alive))
        kept.append(int(order[first]))
        gap = ordered - ordered[first]
        alive &= np.hypot(gap[:, 0], gap[:, 1]) > apart_px
    return kept


def smoothed(centres: np.ndarray, scores: np.ndarray, shape: tuple[int, int], sizes: int,
             stride: int = STRIDE_PX) -> np.ndarray:
    """Each candidate's score averaged over its 3 x 3 grid neighbours of the same angle and size (see `rank`).

    centres: (N, 2) the candidates' (cx, cy) (px), in `candidate_table`'s order."""
    per_centre = len(ANGLES_RAD) * sizes  # candidate_table() emits every angle and size per centre, in order
    rows = centres[::per_centre, 1].astype(int) // stride
    cols = centres[::per_centre, 0].astype(int) // stride
    grid = np.full((shape[0] // stride + 3, shape[1] // stride + 3, per_centre), float(scores.min()))
    grid[rows + 1, cols + 1] = scores.reshape(-1, per_centre)
    box = sum(grid[1 + dy:grid.shape[0] - 1 + dy, 1 + dx:grid.shape[1] - 1 + dx]
              for dy in (-1, 0, 1) for dx in (-1, 0, 1)) / 9.0
    return box[rows, cols].reshape(-1)


def choose(ranked: list[Ranked]) -> Ranked:
    """The gripper whose best grasp is the most likely to succeed."""
    usable = [r for r in ranked if r.rects]
    if not usable:
        raise ValueError("no object in view: nothing to grasp")
    return max(usable, key=lambda r: r.confidence)


def to_grasp(scene: Scene, rect: GraspRect, gripper: str, head_width_m: float = 0.0765,
             max_height_m: float = np.inf) -> TopGrasp:
    """The world grasp of a rectangle: centre, yaw of its width side, top height under the head, jaw opening."""
    points = scene.pixels.points
    h, w = points.shape[:2]
    col, row = int(np.clip(round(rect.cx), 0, w - 1)), int(np.clip(round(rect.cy), 0, h - 1))
    centre = points[row, col]
    step = _pixel_axes(scene.frame)
    direction = np.cos(rect.angle_rad) * step[0] + np.sin(rect.angle_rad) * step[1]
    yaw = float(np.arctan2(direction[1], direction[0]))
    metres_per_px = metres_per_px_at(scene, float(centre[2]))
    # the highest point under the gripper: the head's footprint (jamming) or the rectangle (parallel)
    radius_px = head_width_m / 2 / metres_per_px if gripper == "jamming" else max(rect.width_px, rect.height_px) / 2
    ys, xs = np.ogrid[:h, :w]
    near = (xs - rect.cx) ** 2 + (ys - rect.cy) ** 2 <= radius_px**2
    heights = points[..., 2][near]
    heights = heights[heights < max_height_m]  # the arm passing over the cell is not in the way
    top = float(heights.max()) if heights.size else float(centre[2])
    opening = rect.width_px * metres_per_px if gripper == "parallel" else 0.0
    # the pixel's world point sits on the surface: its xy is the grasp's, seen from straight above
    return TopGrasp(float(centre[0]), float(centre[1]), top, yaw, opening)


def metres_per_px_at(scene: Scene, height_m: float | np.ndarray) -> float | np.ndarray:
    """Size of one pixel (m) on a horizontal plane at height_m (straight-down camera); an array of heights gives
    an array of sizes."""
    return float(np.linalg.norm(_pixel_axes(scene.frame)[0])) * (scene.frame.pose.position[2] - height_m)


def metres_per_px(scene: Scene) -> float:
    """Size of one pixel (m) on the table."""
    return metres_per_px_at(scene, 0.0)


def _pixel_axes(frame: CameraFrame) -> tuple[np.ndarray, np.ndarray]:
    """World directions of one pixel step along the image's columns and rows, per metre of depth."""
    rot = quat_matrix(frame.pose.orientation)
    f = frame.intrinsics[0, 0]
    return rot[:, 0] / f, rot[:, 1] / f
