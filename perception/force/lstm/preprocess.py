"""What the image-sequence LSTM is fed (seed 002, sec. 4.1), shared by training and the runtime estimator.

A camera frame -> the centre square (a fraction of the shorter side; the seed's answer to background clutter) ->
grey -> 20 x 20 px by area averaging -> histogram equalisation (the seed's compensation for illumination) ->
float32 in [0, 1], flattened row by row to 400 values. Imports numpy and OpenCV only.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

__all__ = ["LSTMPreprocess", "centre_crop", "prepare_frame", "prepare_sequence"]


@dataclass(frozen=True)
class LSTMPreprocess:
    """How a camera frame becomes one time step's input vector."""

    crop_fraction: float = 0.5  # side of the centre square crop as a fraction of the frame's shorter side (0, 1]
    side_px: int = 20  # the crop is resized to side_px x side_px (the seed's 20 x 20); the input has side_px**2 values
    equalise: bool = True  # histogram equalisation of the small grey image (cv2.equalizeHist), as in the seed

    def __post_init__(self) -> None:
        if not 0.0 < self.crop_fraction <= 1.0:
            raise ValueError(f"crop_fraction {self.crop_fraction} is not in (0, 1]")
        if self.side_px < 1:
            raise ValueError(f"side_px {self.side_px} is not a positive number of pixels")

    @property
    def features(self) -> int:
        """Length of one prepared frame (side_px**2)."""
        return self.side_px * self.side_px


def centre_crop(image: np.ndarray, fraction: float) -> np.ndarray:
    """The centre square of an (H, W[, C]) image, `fraction` of its shorter side wide (at least 1 px)."""
    h, w = image.shape[:2]
    side = max(1, int(round(fraction * min(h, w))))
    top, left = (h - side) // 2, (w - side) // 2
    return image[top:top + side, left:left + side]


def prepare_frame(rgb: np.ndarray, cfg: LSTMPreprocess = LSTMPreprocess()) -> np.ndarray:
    """One frame (H, W, 3) RGB or (H, W) grey, uint8 -> (side_px**2,) float32 in [0, 1]."""
    if rgb.dtype != np.uint8:
        raise TypeError(f"frames must be uint8, got {rgb.dtype}")
    if rgb.ndim not in (2, 3) or (rgb.ndim == 3 and rgb.shape[2] != 3):
        raise ValueError(f"a frame is (H, W, 3) RGB or (H, W) grey, got shape {rgb.shape}")
    crop = np.ascontiguousarray(centre_crop(rgb, cfg.crop_fraction))
    grey = cv2.cvtColor(crop, cv2.COLOR_RGB2GRAY) if crop.ndim == 3 else crop
    small = cv2.resize(grey, (cfg.side_px, cfg.side_px), interpolation=cv2.INTER_AREA)
    if cfg.equalise:
        small = cv2.equalizeHist(small)
    return (small.astype(np.float32) / 255.0).reshape(-1)


def prepare_sequence(frames: np.ndarray, cfg: LSTMPreprocess = LSTMPreprocess()) -> np.ndarray:
    """A stack of frames (N, H, W, 3) uint8 -> (N, side_px**2) float32 in [0, 1]."""
    out = np.empty((len(frames), cfg.features), np.float32)
    for i, frame in enumerate(frames):
        out[i] = prepare_frame(frame, cfg)
    return out
