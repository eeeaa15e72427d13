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

__all__ = ["CAMERA_PX", "PRESSURE_SCALE_PA", "TRAINED_PALM_LEVEL", "as_trained_exposure", "palm_level", "prepare_image"]

# The wrist camera rides on the palm, so the palm's underside fills the same rows of every wrist frame, lit the same:
# its level tells the camera's exposure. The networks were trained at one exposure, where the palm's mean level is
# this (of 255): 205.4 to 209.4 over every frame of the default, the fragile egg's and the eclair's runs in the clean
# cell (`tests/perception/test_exposure.py` renders it). The real world's exposure (gain within +-15 %, swinging
# +-10 %) moved it to 158 to 194 in one run, and the joint network's heat maps widened until the monitor read them
# as an occlusion (31 of 54 real-world fragile runs aborted so).
TRAINED_PALM_LEVEL = 206.5
PALM_ROWS = (0.05, 0.20)  # the palm's rows, as fractions of the frame's height ...
PALM_COLS = (0.05, 0.95)  # ... and its columns: outside the middle 60 % that an object in the fingers can cover
EXPOSURE_DEAD_BAND = 0.02  # a gain within 1 +- this is the trained exposure: the frame is used as it is
EXPOSURE_RANGE = (0.7, 1.3)  # a gain outside this is no exposure (the palm itself hidden or lit otherwise): no change


def palm_level(rgb: np.ndarray) -> float:
    """The mean level (0..255) of the palm's rows of a wrist frame (H, W, 3) uint8."""
    h, w = rgb.shape[:2]
    return float(rgb[int(PALM_ROWS[0] * h):int(PALM_ROWS[1] * h), int(PALM_COLS[0] * w):int(PALM_COLS[1] * w)].mean())


def as_trained_exposure(rgb: np.ndarray, trained_level: float = TRAINED_PALM_LEVEL) -> np.ndarray:
    """A wrist frame (H, W, 3) uint8 brought back to the exposure the networks were trained at: divided by the gain
    its palm shows against the trained level. Returned as it is where the gain is within the dead band or out of
    range."""
    gain = palm_level(rgb) / trained_level
    if abs(gain - 1.0) <= EXPOSURE_DEAD_BAND or not EXPOSURE_RANGE[0] <= gain <= EXPOSURE_RANGE[1]:
        return rgb
    return np.clip(np.rint(rgb.astype(np.float32) / gain), 0, 255).astype(np.uint8)


def prepare_image(rgb: np.ndarray, image_px: int) -> np.ndarray:
    """A wrist image (H, W, 3) uint8 resized (area filter) to the networks' (image_px, image_px, 3)."""
    if rgb.shape[0] == image_px and rgb.shape[1] == image_px:
        return np.ascontiguousarray(rgb)
    return cv2.resize(rgb, (image_px, image_px), interpolation=cv2.INTER_AREA)
