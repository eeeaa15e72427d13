"""The seed's error measures (MSE, MAE, MAPE) and contact recall around gripping and releasing."""

from __future__ import annotations

import numpy as np

from perception.force.sources import ContactHysteresis

MAPE_EPS_N = 0.05  # the seed's small epsilon for MAPE where the true force is zero (N): 5x the load cell's noise
CONTACT_WINDOW_S = 1.0  # Table III counts frames within this time of a true contact change (s)
NOISE_EDGES_N = (0.0, 0.05, 0.3, 1.0, 2.0, 4.0, 8.0)  # bins of an estimate (N) its error is measured in: the force
# observer's noise models (the network's, its frame-to-frame part, the physics estimate's)
STEADY_N = 0.05  # a frame whose true force moved less than this since the last is a steady grip (N)


def steady(true_n: np.ndarray) -> np.ndarray:
    """Which frames of one episode (N,) bool are in a steady grip: the first, and each whose true force moved less
    than `STEADY_N` since the last."""
    return np.r_[True, np.abs(np.diff(np.asarray(true_n))) < STEADY_N][: len(true_n)]


def steady_frames(pairs: list[tuple[np.ndarray, np.ndarray]]) -> tuple[np.ndarray, np.ndarray]:
    """Episodes' (estimate, true force) pairs (N, per frame) joined over their steady frames (`steady`): (estimate,
    true force) (N)."""
    kept = [steady(true) for _, true in pairs]
    return (np.concatenate([np.empty(0)] + [p[k] for (p, _), k in zip(pairs, kept)]),
            np.concatenate([np.empty(0)] + [t[k] for (_, t), k in zip(pairs, kept)]))


def rms_per_bin(err_n: np.ndarray, estimate_n: np.ndarray, min_frames: int = 10) -> list[float]:
    """The RMS of err_n (N) per bin of the estimate (N) (`NOISE_EDGES_N`); a bin with fewer than min_frames takes the
    worst bin's; [] when every bin has too few."""
    idx = np.digitize(estimate_n, NOISE_EDGES_N[1:])
    sigma = np.array([np.sqrt(np.mean(err_n[idx == b] ** 2)) if (idx == b).sum() >= min_frames else np.nan
                      for b in range(len(NOISE_EDGES_N))])
    if np.isnan(sigma).all():
        return []
    return [float(v) for v in np.where(np.isnan(sigma), np.nanmax(sigma), sigma)]


def jitter_model(episodes: list[tuple[np.ndarray, np.ndarray]]) -> list[float]:
    """The frame-to-frame part of an estimate's error (N) per bin of the estimate, from (estimate, true force) per
    episode: the RMS of the error's change between steady frames, over the square root of 2. A bias that lasts the
    grasp cancels in the change; a frame's own noise, independent of the last's, is counted twice. [] without
    enough frames."""
    change, later = [np.empty(0)], [np.empty(0)]
    for pred, true in episodes:
        kept = steady(true)[1:]
        change.append(np.diff(pred - true)[kept])
        later.append(pred[1:][kept])
    return [v / np.sqrt(2.0) for v in rms_per_bin(np.concatenate(change), np.concatenate(later))]


def errors(true_n: np.ndarray, pred_n: np.ndarray, eps_n: float = MAPE_EPS_N) -> dict[str, float]:
    """MSE (N^2), MAE (N) and MAPE (%), the last with |Y| floored at eps_n."""
    true_n, pred_n = np.asarray(true_n, float), np.asarray(pred_n, float)
    err = pred_n - true_n
    return {
        "mse": float(np.mean(err**2)),
        "mae": float(np.mean(np.abs(err))),
        "mape": float(100.0 * np.mean(np.abs(err) / np.maximum(np.abs(true_n), eps_n))),
        "frames": int(len(true_n)),
    }


MAPE_BINS_N = (0.0, 0.05, 0.3, 1.0, 2.0, 4.0, np.inf)  # bins of the true force a MAPE is split over (N)


def mape_by_force(true_n: np.ndarray, pred_n: np.ndarray) -> list[dict[str, float]]:
    """Where an estimate's MAPE (`errors`) comes from, per bin of the true force (`MAPE_BINS_N`) holding frames: the
    share of the frames, their own MAPE (%), their share of the whole MAPE, and their mean error (N)."""
    true_n, pred_n = np.asarray(true_n, float), np.asarray(pred_n, float)
    whole = errors(true_n, pred_n)["mape"] * len(true_n)
    rows = []
    for lo, hi in zip(MAPE_BINS_N[:-1], MAPE_BINS_N[1:]):
        m = (true_n >= lo) & (true_n < hi)
        if m.any():
            mape = errors(true_n[m], pred_n[m])["mape"]
            rows.append({"from_n": lo, "to_n": hi, "frames": float(m.mean()), "mape": mape,
                         "share": mape * m.sum() / whole, "mean_error_n": float(np.mean(pred_n[m] - true_n[m]))})
    return rows


def contact_flags(pred_n: np.ndarray, episode: np.ndarray, rule: ContactHysteresis | None = None) -> np.ndarray:
    """Contact declared from a force-estimate sequence by hysteresis, restarted at each episode."""
    rule = rule or ContactHysteresis()
    flags = np.zeros(len(pred_n), bool)
    state, last = False, None
    for i, (f, ep) in enumerate(zip(pred_n, episode)):
        if ep != last:
            state, last = False, ep
        state = rule.next(state, float(f))
        flags[i] = state
    return flags


def contact_scores(true_contact: np.ndarray, pred_contact: np.ndarray, episode: np.ndarray,
                   frame_hz: float, window_s: float = CONTACT_WINDOW_S) -> dict[str, float]:
    """Recall on gripping and on releasing (frames within window_s of a true onset or release), and
    the false-contact rate over every frame without true contact."""
    half = int(round(window_s * frame_hz))
    grip = np.zeros(len(true_contact), bool)
    release = np.zeros(len(true_contact), bool)
    for ep in np.unique(episode):
        idx = np.flatnonzero(episode == ep)
        c = true_contact[idx].astype(int)
        for edge in np.flatnonzero(np.diff(c)) + 1:
            target = grip if c[edge] == 1 else release
            target[idx[max(0, edge - half):edge + half]] = True
    def recall(window: np.ndarray) -> float:
        positives = window & true_contact
        return float(pred_contact[positives].mean()) if positives.any() else float("nan")

    negatives = ~true_contact
    return {
        "recall_grip": recall(grip),
        "recall_release": recall(release),
        "recall_avg": float(np.nanmean([recall(grip), recall(release)])),
        "false_contact_rate": float(pred_contact[negatives].mean()) if negatives.any() else float("nan"),
        "window_frames": int(2 * half),
    }
