"""A linear Kalman filter, x' = F x + B u + w, z = H x + v: the one `ForceObserver` runs.

It computes what filterpy's `KalmanFilter` does, operation for operation (predict; update with the Joseph form
of the covariance), so the estimates are the same to the bit (`tests/perception/test_kalman.py` holds it to
filterpy): filterpy's import brings scipy.stats and scipy.ndimage with it, 1.5 s of every process's start here.
"""

from __future__ import annotations

import numpy as np


def white_noise_q(dt_s: float, variance: float) -> np.ndarray:
    """The process noise (2 x 2) of a constant-rate model driven by white noise of `variance` in its second
    derivative, discretised over dt_s (filterpy's `Q_discrete_white_noise(2, dt_s, variance)`)."""
    return np.array([[0.25 * dt_s**4, 0.5 * dt_s**3], [0.5 * dt_s**3, dt_s**2]]) * variance


class KalmanFilter:
    """State x (n, 1) and covariance P (n, n) under a linear model with a control input."""

    def __init__(self, F: np.ndarray, H: np.ndarray, B: np.ndarray, Q: np.ndarray, x: np.ndarray,
                 P: np.ndarray) -> None:
        self.F, self.H, self.B, self.Q = F, H, B, Q
        self.x, self.P = x, P
        self._eye = np.eye(len(x))

    def predict(self, u: np.ndarray) -> None:
        """One step of the model with control u (m, 1): x = F x + B u, P = F P F' + Q."""
        self.x = np.dot(self.F, self.x) + np.dot(self.B, u)
        self.P = np.dot(np.dot(self.F, self.P), self.F.T) + self.Q

    def update(self, z: np.ndarray, R: np.ndarray) -> None:
        """Fuse a measurement z (k, 1) of noise covariance R (k, k)."""
        y = z - np.dot(self.H, self.x)
        pht = np.dot(self.P, self.H.T)
        gain = np.dot(pht, np.linalg.inv(np.dot(self.H, pht) + R))
        self.x = self.x + np.dot(gain, y)
        i_kh = self._eye - np.dot(gain, self.H)
        self.P = np.dot(np.dot(i_kh, self.P), i_kh.T) + np.dot(np.dot(gain, R), gain.T)
