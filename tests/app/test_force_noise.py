"""The network's noise model: its whole error per bin (the reported variance) and the frame-to-frame part of it
(what the Kalman filter weighs a frame by), and how the shipped source carries both."""

from __future__ import annotations

import numpy as np
import pytest

from app.force.shipped import noise_model
from perception.force.metrics import NOISE_EDGES_N, jitter_model
from perception.force.origripnet import WEIGHTS_DIR, OriGripNet, load_shipped, read_manifest


def _episodes(bias_n: float, jitter_n: float, n: int = 12, frames: int = 200) -> list[tuple[np.ndarray, np.ndarray]]:
    """Steady grips at 0.5 N, each read with its own bias (+-bias_n) and white noise of jitter_n (N)."""
    rng = np.random.default_rng(3)
    out = []
    for k in range(n):
        true = np.full(frames, 0.5)
        out.append((true + (bias_n if k % 2 else -bias_n) + rng.normal(0.0, jitter_n, frames), true))
    return out


def test_the_frame_to_frame_part_leaves_out_a_bias_that_lasts_the_grasp() -> None:
    episodes = _episodes(bias_n=0.15, jitter_n=0.03)
    jitter = jitter_model(episodes)
    pred, true = np.concatenate([p for p, _ in episodes]), np.concatenate([t for _, t in episodes])
    whole = noise_model(pred, true)["noise_sigma_n"]
    b = int(np.digitize(0.5, NOISE_EDGES_N[1:]))  # the 0.3 to 1 N bin
    assert jitter[b] == pytest.approx(0.03, rel=0.1)
    assert whole[b] == pytest.approx(np.hypot(0.15, 0.03), rel=0.1)


def test_a_frame_carries_its_bins_whole_error_and_its_frame_to_frame_part() -> None:
    edges, sigma, jitter = (0.0, 0.05, 0.3, 1.0), (0.02, 0.14, 0.12, 0.15), (0.01, 0.04, 0.05, 0.2)
    net = OriGripNet(0.03, 64, edges, sigma, None, jitter)
    est = net.measurement(0.5, np.zeros((8, 2)), np.full(8, 0.3), True, 1.0)
    assert est.variance_n2 == pytest.approx(0.15**2)  # in contact: the worst contact bin's whole error
    assert est.jitter_variance_n2 == pytest.approx(0.05**2)  # its own bin's frame-to-frame part
    assert net.measurement(0.01, np.zeros((8, 2)), np.full(8, 0.3), False, 1.0).jitter_variance_n2 == pytest.approx(1e-4)
    assert net.jitter_variance_at(5.0) == pytest.approx(0.15**2)  # never more than the whole
    assert OriGripNet(0.03, 64, edges, sigma).measurement(0.5, np.zeros((8, 2)), np.full(8, 0.3), True, 1.0) \
        .jitter_variance_n2 is None  # never measured: the filter weighs the frame by its whole error


def test_the_shipped_source_reads_the_frame_to_frame_part_calibrate_force_recorded() -> None:
    entry = read_manifest()["grippers"]["origami3"]
    assert "noise_jitter_sigma_n" in entry, f"{WEIGHTS_DIR}/manifest.json: run gripcell calibrate force"
    net = load_shipped("origami3")
    assert net.noise_jitter_sigma_n == tuple(entry["noise_jitter_sigma_n"])
    assert all(j <= s for j, s in zip(net.noise_jitter_sigma_n[1:], net.noise_sigma_n[1:]))  # a part of the whole


def test_the_mape_is_split_by_the_true_force_as_computed_by_hand() -> None:
    """Per bin of the true force: APEs 20 and 0 % under 0.05 N (|Y| floored at 0.05), 100 % at 0.1 N, 20 % at 0.5 N,
    10 % at 3 N, 0 at 5 N; 150 in all, so the lightest bin holds 20 / 150 of the MAPE."""
    from perception.force.metrics import mape_by_force

    rows = mape_by_force(np.array([0.0, 0.0, 0.1, 0.5, 3.0, 5.0]), np.array([0.01, 0.0, 0.2, 0.4, 3.3, 5.0]))
    assert [r["from_n"] for r in rows] == [0.0, 0.05, 0.3, 2.0, 4.0]  # 1 to 2 N holds no frame
    assert [r["mape"] for r in rows] == pytest.approx([10.0, 100.0, 20.0, 10.0, 0.0])
    assert rows[0]["share"] == pytest.approx(20 / 150) and rows[0]["frames"] == pytest.approx(2 / 6)
    assert rows[2]["mean_error_n"] == pytest.approx(-0.1) and sum(r["share"] for r in rows) == pytest.approx(1.0)
