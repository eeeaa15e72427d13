"""The LSTM evaluation's tables against known answers: MSE, PSNR and the MSE over the forces' variance, and the
loading/unloading gap at equal travel."""

from __future__ import annotations

import numpy as np
import pytest

from app.lstm import evaluate
from app.lstm.evaluate import hysteresis, table


def _press(n: int = 200, gap_n: float = 0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A press in and out: stage travel (m), the loading flag and a force of 100 N/m of travel that reads gap_n/2
    more on loading and gap_n/2 less on unloading."""
    stage = np.concatenate([np.linspace(0.0, 0.02, n), np.linspace(0.02, 0.0, n)])
    loading = np.arange(2 * n) < n
    force = 100.0 * stage + np.where(loading, gap_n / 2, -gap_n / 2)
    return stage, loading, force


def _result(truth: np.ndarray, lstm: np.ndarray, single: np.ndarray, stage: np.ndarray, loading: np.ndarray) -> evaluate.TestResult:
    return evaluate.TestResult("set", truth, lstm, single, stage, loading, np.arange(len(truth)) / 60.0)


def test_table_gives_mse_psnr_and_the_share_of_the_forces_variance() -> None:
    stage, loading, truth = _press()
    trials = [[_result(truth, truth + 0.1, truth - 0.2, stage, loading) for _ in range(4)] for _ in range(2)]
    lstm, single = table(trials), table(trials, "single")
    assert lstm["mse"] == pytest.approx(0.01) and single["mse"] == pytest.approx(0.04)
    assert lstm["psnr_db"] == pytest.approx(20.0) and single["psnr_db"] == pytest.approx(10 * np.log10(25))
    assert [r["test_set"] for r in lstm["rows"]] == [1, 2, 3, 4]
    assert lstm["force_var_n2"] == pytest.approx(np.var(truth))
    assert lstm["mse_of_var"] == pytest.approx(0.01 / np.var(truth))
    doubled = [[_result(2 * truth, 2 * truth + 0.2, 2 * truth, stage, loading)] for _ in range(2)]
    assert table(doubled)["mse_of_var"] == pytest.approx(lstm["mse_of_var"])  # the same error relative to the range


def test_hysteresis_shows_who_reads_the_loading_gap() -> None:
    stage, loading, truth = _press(gap_n=0.2)
    no_gap = 100.0 * stage  # what a network that sees the depth alone can give
    h = hysteresis([_result(truth, truth, no_gap, stage, loading)])
    assert h["bins"], "loading and unloading share the travel"
    inner = [b for b in h["bins"] if b["stage_mm"][0] > 1.0]  # away from the rest, where the truth is not clipped
    assert all(b["truth_gap_n"] == pytest.approx(0.2, abs=0.01) for b in inner)
    assert all(b["lstm_gap_n"] == pytest.approx(0.2, abs=0.01) and abs(b["single_gap_n"]) < 0.01 for b in inner)
    assert h["loading"]["lstm_rmse_n"] == pytest.approx(0.0, abs=1e-12)
    assert h["loading"]["single_rmse_n"] == pytest.approx(0.1, rel=0.05)  # half the gap off on either direction
    assert h["unloading"]["single_rmse_n"] == pytest.approx(0.1, rel=0.05)
