"""The seed's error measures for the LSTM force estimator (seed 002, Tables 3 to 8): MSE (N^2) and PSNR (dB).

The seed does not define its PSNR. Its pairs fit 10 log10(peak^2 / MSE) with a 1 N peak: Table 3's MSE 0.0021 N^2
gives 26.78 dB against its 26.86, Table 4's 0.040 gives 13.98 against 14.02. Its PSNRs lie at or a little above
that curve (Table 8: 0.015 -> 18.24 against 18.44), as a mean of per-trial PSNRs must lie above the PSNR of the mean
MSE (Jensen); `mean_psnr_db` is that average, for tables that average over trials as the seed does.
"""

from __future__ import annotations

import numpy as np

PEAK_N = 1.0  # the peak force of the seed's PSNR (N): its tables fit a 1 N peak, not the forces' range

__all__ = ["PEAK_N", "mean_psnr_db", "mse_n2", "psnr_db"]


def mse_n2(true_n: np.ndarray, pred_n: np.ndarray) -> float:
    """Mean squared error (N^2) of force estimates (N,) against the truth (N,)."""
    err = np.asarray(pred_n, np.float64) - np.asarray(true_n, np.float64)
    return float(np.mean(err**2))


def psnr_db(mse: float, peak_n: float = PEAK_N) -> float:
    """10 log10(peak_n^2 / mse) (dB) of an MSE (N^2); infinite for a zero MSE."""
    if mse < 0.0:
        raise ValueError(f"an MSE cannot be negative ({mse})")
    return float("inf") if mse == 0.0 else float(10.0 * np.log10(peak_n**2 / mse))


def mean_psnr_db(mses: np.ndarray, peak_n: float = PEAK_N) -> float:
    """The mean of the PSNRs (dB) of several trials' MSEs (N^2), as the seed's "average PSNR" columns."""
    return float(np.mean([psnr_db(float(m), peak_n) for m in np.asarray(mses).ravel()]))
