"""What a real cell adds that a clean simulation lacks: a camera sensor's noise and exposure, a table with a grain,
and objects that do not break exactly at their declared force.

Each is off by default and seeded by the cell's seed; like the faults, the camera's part acts only on what the
cell reports (its images), applied by the cell at delivery, so a frame rendered in a mirror process and one
rendered on the control core come out the same.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sim_cell.bounds import Fraction, NonNegative, Seconds
from sim_cell.interface import CameraFrame


@dataclass(frozen=True)
class SensorConfig:
    """The wrist camera's sensor: read noise and an exposure that is not the one the networks were trained at."""

    noise_sigma: NonNegative = 0.0  # read noise, standard deviation per pixel and channel (of 255)
    exposure_spread: Fraction = 0.0  # the run's exposure gain is drawn within 1 +- this ...
    exposure_swing: Fraction = 0.0  # ... and swings by +- this share of it over `exposure_period_s` (auto-exposure
    # hunting as the scene changes)
    exposure_period_s: Seconds = 4.0  # (s)

    @property
    def active(self) -> bool:
        return self.noise_sigma > 0 or self.exposure_spread > 0 or self.exposure_swing > 0


REAL_SENSOR = SensorConfig(noise_sigma=3.0, exposure_spread=0.15, exposure_swing=0.1)  # the real world's wrist camera:
# read noise of 3/255, the run's exposure within +-15 % and swinging +-10 % over 4 s
REAL_BREAK_SPREAD = 0.2  # the real world's objects break within +-20 % of their declared force (the controller knows
# the declared one)


class WristSensor:
    """Applies a `SensorConfig` to each wrist frame: the same frame (by its stamp) always comes out the same."""

    def __init__(self, config: SensorConfig, seed: int) -> None:
        rng = np.random.default_rng(seed + 7_000_003)
        self.config = config
        self._seed = seed
        self.gain = 1.0 + float(rng.uniform(-config.exposure_spread, config.exposure_spread))
        self._phase = float(rng.uniform(0.0, 2.0 * np.pi))

    def apply(self, frame: CameraFrame) -> CameraFrame:
        c = self.config
        gain = self.gain * (1.0 + c.exposure_swing * np.sin(2.0 * np.pi * frame.stamp_s / c.exposure_period_s + self._phase))
        rng = np.random.default_rng((self._seed, int(round(frame.stamp_s * 1e6))))
        rgb = frame.rgb.astype(np.float32) * gain + rng.normal(0.0, c.noise_sigma, frame.rgb.shape).astype(np.float32)
        return CameraFrame(np.clip(np.rint(rgb), 0, 255).astype(np.uint8), frame.depth, frame.stamp_s, frame.pose,
                           frame.intrinsics)


def table_texture(rgba: tuple[float, float, float, float], seed: int, folder: Path, size: int = 128) -> Path:
    """A wood-like grain around the table's colour, written as an uncompressed TGA (PyBullet's loader reads it, not
    PPM): streaks along
    x at a seeded frequency and phase, and blotches, within +-8 % of the colour. Stronger, the grain would pass the
    overhead planner's background model (a pixel 40 of 255 off the empty table's colour is the object's)."""
    rng = np.random.default_rng(seed + 31_337)
    y, x = np.mgrid[0:size, 0:size] / size
    streaks = np.sin(2 * np.pi * (rng.uniform(6, 14) * y + 0.6 * np.sin(2 * np.pi * rng.uniform(1, 3) * x)))
    blotch = np.zeros((size, size))
    for _ in range(12):
        cx, cy, r = rng.uniform(0, 1, 2).tolist() + [rng.uniform(0.04, 0.15)]
        blotch += np.exp(-((x - cx) ** 2 + (y - cy) ** 2) / (2 * r * r))
    shade = 1.0 + 0.04 * streaks + 0.05 * (blotch / blotch.max() - 0.5) + rng.normal(0, 0.01, (size, size))
    shade = np.clip(shade, 0.92, 1.08)
    base = np.maximum(np.asarray(rgba[:3], float), 0.06)  # black would stay black under any gain
    image = np.clip(base[None, None, :] * shade[..., None] * 255.0, 0, 255).astype(np.uint8)
    path = folder / f"table_{seed}.tga"
    header = bytes([0, 0, 2, 0, 0, 0, 0, 0, 0, 0, 0, 0]) + size.to_bytes(2, "little") * 2 + bytes([24, 0x20])
    path.write_bytes(header + image[..., ::-1].tobytes())  # BGR, rows from the top
    return path


def drawn_break_force(declared_n: float | None, spread: float, seed: int) -> float | None:
    """The force (N) at which this run's object truly breaks: the declared one, drawn within +-spread of it."""
    if declared_n is None or spread <= 0:
        return declared_n
    return float(declared_n * (1.0 + np.random.default_rng(seed + 2_718_281).uniform(-spread, spread)))
