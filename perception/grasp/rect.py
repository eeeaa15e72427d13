"""Oriented grasping rectangles in the image, and the Cornell rectangle metric."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np


@dataclass(frozen=True)
class GraspRect:
    """An oriented rectangle in image pixels (seed 001, sec. IV-A).

    The first side (width) runs along `angle_rad`: for a parallel gripper it is the closing
    direction, so the jaws sit on the two short ends; for a jamming gripper the rectangle
    approximates the contact area.
    """

    cx: float  # centre column (px)
    cy: float  # centre row (px)
    angle_rad: float  # direction of the width side from the image +x (column) axis, wrapped to [-pi/2, pi/2)
    width_px: float  # along angle_rad (px)
    height_px: float  # across it (px)

    def corners(self) -> np.ndarray:
        """The four corners (4, 2) as (column, row), in order around the rectangle."""
        c, s = np.cos(self.angle_rad), np.sin(self.angle_rad)
        u = np.array([c, s]) * self.width_px / 2
        v = np.array([-s, c]) * self.height_px / 2
        centre = np.array([self.cx, self.cy])
        return np.stack([centre - u - v, centre + u - v, centre + u + v, centre - u + v])


def rect_table(rects: list[GraspRect] | np.ndarray) -> np.ndarray:
    """Rectangles as a table (N, 5) of (cx, cy, angle_rad, width_px, height_px), the columns the scorers read; a table
    is returned as it is."""
    if isinstance(rects, np.ndarray):
        return rects
    return np.array([[r.cx, r.cy, r.angle_rad, r.width_px, r.height_px] for r in rects], dtype=float).reshape(-1, 5)


def table_rects(table: np.ndarray) -> list[GraspRect]:
    """The rectangles of a table (N, 5) (`rect_table`)."""
    return [GraspRect(*(float(v) for v in row)) for row in table]


def wrap_angle(angle_rad: float) -> float:
    """A rectangle's direction wrapped to [-pi/2, pi/2): a rectangle is the same turned by pi."""
    return float((angle_rad + np.pi / 2) % np.pi - np.pi / 2)


def angle_difference(a_rad: float, b_rad: float) -> float:
    """Smallest difference (rad, 0..pi/2) between two rectangle directions, with the wrap at +-90 deg."""
    d = abs(wrap_angle(a_rad) - wrap_angle(b_rad)) % np.pi
    return float(min(d, np.pi - d))


def iou(a: GraspRect, b: GraspRect) -> float:
    """Intersection over union of two oriented rectangles."""
    pa, pb = a.corners().astype(np.float32), b.corners().astype(np.float32)
    inter, _ = cv2.intersectConvexConvex(pa, pb)
    union = a.width_px * a.height_px + b.width_px * b.height_px - inter
    return float(inter / union) if union > 0 else 0.0


def cornell_match(predicted: GraspRect, truth: list[GraspRect], min_iou: float = 0.25,
                  max_angle_rad: float = np.radians(30.0)) -> bool:
    """The Cornell grasp data set's metric: some true rectangle within 30 deg and above 25 % IoU."""
    return any(angle_difference(predicted.angle_rad, t.angle_rad) < max_angle_rad and iou(predicted, t) > min_iou
               for t in truth)
