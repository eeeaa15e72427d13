"""Fault injection: what a real cell does to a controller on a bad day, switched on from the command line.

Each fault acts on what the cell reports (never on the physics) from `start_s` for `duration_s`:
the wrist camera drops its frames, freezes on one image or is occluded; the pressure sensor reads
with a bias or with heavy noise.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from sim_cell.bounds import Finite, Fraction, NonNegative, Seconds, SecondsOrZero
from sim_cell.interface import CameraFrame, Observation


@dataclass(frozen=True)
class FaultConfig:
    """One injected fault and when it acts."""

    name: str  # one of FAULTS
    start_s: SecondsOrZero = 3.2  # sim time it starts (s): by default while the fingers close on the object
    duration_s: Seconds = 3.0  # how long it lasts (s)
    pressure_bias_pa: Finite = 15e3  # pressure-bias: added to the sensor's reading (Pa)
    pressure_noise_pa: NonNegative = 8e3  # pressure-noise: standard deviation of the extra sensor noise (Pa)
    occluded_fraction: Fraction = 0.6  # occlusion: the central square of the wrist image this wide is covered

    def __post_init__(self) -> None:
        if self.name not in FAULTS:
            raise KeyError(f"unknown fault {self.name!r} (known: {', '.join(FAULTS)})")


class FaultInjector:
    """Applies a `FaultConfig` to each observation the cell reports."""

    def __init__(self, config: FaultConfig, rng: np.random.Generator) -> None:
        self.config = config
        self._rng = rng
        self._frozen: CameraFrame | None = None
        self._effect = _EFFECTS[config.name]

    def active(self, stamp_s: float) -> bool:
        c = self.config
        return c.start_s <= stamp_s < c.start_s + c.duration_s

    def apply(self, obs: Observation) -> Observation:
        if not self.active(obs.stamp_s):
            if obs.wrist is not None:
                self._frozen = obs.wrist
            return obs
        return self._effect(self, obs)

    def _drop_frames(self, obs: Observation) -> Observation:
        return replace(obs, wrist=None, markers_m=None)

    def _freeze_image(self, obs: Observation) -> Observation:
        if obs.wrist is None or self._frozen is None:
            return obs
        return replace(obs, wrist=replace(obs.wrist, rgb=self._frozen.rgb.copy()))

    def _occlusion(self, obs: Observation) -> Observation:
        if obs.wrist is None:
            return obs
        rgb = obs.wrist.rgb.copy()
        h, w = rgb.shape[:2]
        half_h, half_w = int(h * self.config.occluded_fraction / 2), int(w * self.config.occluded_fraction / 2)
        rgb[h // 2 - half_h:h // 2 + half_h, w // 2 - half_w:w // 2 + half_w] = (96, 80, 70)  # a hand, a cable
        return replace(obs, wrist=replace(obs.wrist, rgb=rgb))

    def _pressure_bias(self, obs: Observation) -> Observation:
        return replace(obs, pressure_measured_pa=obs.pressure_measured_pa + self.config.pressure_bias_pa)

    def _pressure_noise(self, obs: Observation) -> Observation:
        noise = float(self._rng.normal(0.0, self.config.pressure_noise_pa))
        return replace(obs, pressure_measured_pa=obs.pressure_measured_pa + noise)


_EFFECTS: dict[str, Callable[[FaultInjector, Observation], Observation]] = {  # the one registry of faults
    "drop-frames": FaultInjector._drop_frames,
    "freeze-image": FaultInjector._freeze_image,
    "pressure-bias": FaultInjector._pressure_bias,
    "pressure-noise": FaultInjector._pressure_noise,
    "occlusion": FaultInjector._occlusion,
}
FAULTS = tuple(_EFFECTS)
