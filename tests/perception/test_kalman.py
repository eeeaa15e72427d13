"""The force observer's Kalman filter computes filterpy's KalmanFilter to the bit (filterpy, a dev dependency, is
the reference; the runtime does not import it)."""

from __future__ import annotations

import numpy as np
from filterpy.common import Q_discrete_white_noise
from filterpy.kalman import KalmanFilter as Reference

from perception.force.kalman import KalmanFilter, white_noise_q


def test_predicts_and_updates_as_filterpy_does_to_the_bit() -> None:
    rng = np.random.default_rng(7)
    dt = 1 / 60
    q = white_noise_q(dt, 40.0**2)
    assert np.array_equal(q, Q_discrete_white_noise(2, dt, 40.0**2))
    ours = KalmanFilter(np.array([[1.0, dt], [0.0, 1.0]]), np.array([[1.0, 0.0]]), np.array([[2e-5], [0.0]]), q,
                        np.zeros((2, 1)), np.diag([0.5**2, 1.0]))
    ref = Reference(dim_x=2, dim_z=1, dim_u=1)
    ref.F, ref.H, ref.B, ref.Q = ours.F, ours.H, ours.B, q
    ref.x, ref.P = np.zeros((2, 1)), np.diag([0.5**2, 1.0])
    for step in range(600):
        u = np.array([[rng.normal(0, 500.0)]])
        ours.predict(u)
        ref.predict(u=u)
        if step % 2 == 0:  # a measurement every other tick, of a noise that changes
            z, r = np.array([[rng.normal(1.0, 0.3)]]), np.array([[rng.uniform(0.001, 0.1)]])
            ours.update(z, r)
            ref.update(z, R=r)
        assert np.array_equal(ours.x, ref.x) and np.array_equal(ours.P, ref.P), f"step {step}"
    assert 0.5 < ours.x[0, 0] < 1.5  # it tracked the measurements (the comparison is not of two idle filters)
