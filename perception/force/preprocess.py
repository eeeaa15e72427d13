"""What the force and joint networks are fed, shared by training and the runtime source.

Images are resized to the network preset's side; pressure and keypoints are scaled to about [0, 1].
Training (`perception.force.train`) and OriGripNet at run time (`perception.force.origripnet`) both
import from here, so the two cannot drift apart and runtime never imports training.
"""

from __future__ import annotations

import cv2
import numpy as np

PRESSURE_SCALE_PA = 100e3  # P is fed to the networks as P / 100 kPa
CAMERA_PX = 128  # the wrist camera's side (px): keypoints are fed as pixels / CAMERA_PX

__all__ = ["CAMERA_PX", "PRESSURE_SCALE_PA", "prepare_image"]


def prepare_image(rgb: np.ndarray, image_px: int) -> np.ndarray:
    """A wrist image (H, W, 3) uint8 resized (area filter) to the networks' (image_px, image_px, 3)."""
    if rgb.shape[0] == image_px and rgb.shape[1] == image_px:
        return np.ascontiguousarray(rgb)
    return cv2.resize(rgb, (image_px, image_px), interpolation=cv2.INTER_AREA)
