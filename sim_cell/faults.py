"""Fault injection: what a real cell does to a controller on a bad day, switched on from the command line.

Each fault acts on what the cell reports (never on the physics) from `start_s` for `duration_s`:
the wrist camera drops its frames, freezes on one image or is occluded; the pressure sensor reads
with a bias or with heavy noise.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from sim_cell.interface import CameraFrame, Observation

FAULTS = ("drop-frames", "freeze-image", "pressure-bias", "pressure-noise", "occlusion")


@dataclass(frozen=True)
class FaultConfig:
    """One injected fault and when it acts."""

    name: str  # one of FAULTS
    start_s: float = 3.2  # sim time it starts (s): by default while the fingers close on the object
    duration_s: float = 3.0  # how long it lasts (s)
    pressure_bias_pa: float = 15e3  # pressure-bias: added to the sensor's reading (Pa)
    pressure_noise_pa: float = 8e3  # pressure-noise: standard deviation of the extra sensor noise (Pa)
    occluded_fraction: float = 0.6  # occlusion: the central square of the wrist image this wide is covered

    def __post_init__(self) -> None:
        if self.name not in FAULTS:
            raise KeyError(f"unknown fault {self.name!r} (known: {', '.join(FAULTS)})")


class FaultInjector:
    """Applies a `FaultConfig` to each observation the cell reports."""

    def __init__(self, config: FaultConfig, rng: np.random.Generator) -> None:
        self.config = config
        self._rng = rng
        self._frozen: CameraFrame | None = None
        self.acted = 0  # observations it changed

    def active(self, stamp_s: float) -> bool:
        c = self.config
        return c.start_s <= stamp_s < c.start_s + c.duration_s

    def apply(self, obs: Observation) -> Observation:
        c = self.config
        if not self.active(obs.stamp_s):
            if obs.wrist is not None:
                self._frozen = obs.wrist
            return obs
        self.acted += 1
        if c.name == "drop-frames":
            return replace(obs, wrist=None, markers_m=None)
        if c.name == "freeze-image" and obs.wrist is not None and self._frozen is not None:
            return replace(obs, wrist=replace(obs.wrist, rgb=self._frozen.rgb.copy()))
        if c.name == "occlusion" and obs.wrist is not None:
            rgb = obs.wrist.rgb.copy()
            h, w = rgb.shape[:2]
            half_h, half_w = int(h * c.occluded_fraction / 2), int(w * c.occluded_fraction / 2)
            rgb[h // 2 - half_h:h // 2 + half_h, w // 2 - half_w:w // 2 + half_w] = (96, 80, 70)  # a hand, a cable
            return replace(obs, wrist=replace(obs.wrist, rgb=rgb))
        if c.name == "pressure-bias":
            return replace(obs, pressure_measured_pa=obs.pressure_measured_pa + c.pressure_bias_pa)
        if c.name == "pressure-noise":
            return replace(obs, pressure_measured_pa=obs.pressure_measured_pa + float(self._rng.normal(0, c.pressure_noise_pa)))
        return obs
