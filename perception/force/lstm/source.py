"""The `lstm` force source: seed 002's image-sequence LSTM on the wrist camera's frames, in the one loop.

Each new wrist frame is pushed once (at the camera's rate, as the network was trained); between frames the last
estimate is held, stamped with its frame's time. Until the window holds `steps` frames (1.3 s at 30 Hz) there is
no estimate and the source reads 0 N: the loop's approach from home takes longer than that, so the window is full
before the fingers or the bed can meet the object. The estimate's variance is the network's validation MSE on
held-out runs per bin of the estimate, recorded in its weight file by `gripcell train lstm` (`noise_sigma_n`, never
falling as the reading rises).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from perception.force.lstm.runtime import LSTMEstimator, load_metrics, shipped_path
from perception.force.sources import ContactHysteresis, ForceEstimate
from sim_cell.interface import Observation

__all__ = ["LSTMSource"]


class LSTMSource:
    """Force (N) from the last window of wrist frames; held between frames."""

    name = "lstm"

    def __init__(self, gripper: str, weights_dir: Path | None = None, contact: ContactHysteresis | None = None) -> None:
        path = shipped_path(gripper, weights_dir)
        self.estimator = LSTMEstimator.load(path)  # WeightsError names what is wrong
        metrics = load_metrics(path)
        mse = metrics.get("val_mse")
        self.variance_n2 = float(mse) if isinstance(mse, (int, float)) and np.isfinite(mse) and mse > 0 else 1.0
        self.noise_edges_n = np.asarray(metrics.get("noise_edges_n", []), float)  # bins of the estimate (N) ...
        self.noise_sigma_n = np.asarray(metrics.get("noise_sigma_n", []), float)  # ... and its held-out error in each
        self._contact_rule = contact or ContactHysteresis()
        self._last = ForceEstimate(0.0, self.variance_n2, False, 0.0)

    def update(self, obs: Observation) -> ForceEstimate:
        if obs.wrist is None:
            return self._last
        value = self.estimator.push(obs.wrist.rgb)
        if value is None:  # the window is still filling
            return self._last
        if not np.isfinite(value):  # the pressure controller vents on a NaN estimate
            self._last = ForceEstimate(float("nan"), float("inf"), self._last.contact, obs.wrist.stamp_s)
            return self._last
        contact = self._contact_rule.next(self._last.contact, value)
        self._last = ForceEstimate(value, self.variance_at(value), contact, obs.wrist.stamp_s, raw_n=value)
        return self._last

    def variance_at(self, force_n: float) -> float:
        """The estimate's variance (N^2) at a reading (N): its bin's held-out error (never less for a higher reading),
        or the validation MSE where the weight file has no bins."""
        if len(self.noise_sigma_n) == 0 or len(self.noise_sigma_n) != len(self.noise_edges_n):
            return self.variance_n2
        k = int(np.clip(np.searchsorted(self.noise_edges_n, force_n, side="right") - 1, 0, len(self.noise_sigma_n) - 1))
        return float(self.noise_sigma_n[k]) ** 2
