"""The linear ranking SVM of seed 001, sec. IV-B: f(G) = w . phi(G), learned from pairs.

Within each image (a query), every good rectangle should outscore every bad one by a margin:
minimise 1/2 |w|^2 + C sum over pairs max(0, 1 - w . (phi_good - phi_bad))^2, the primal
RankSVM with the squared hinge (Chapelle and Keerthi 2010), by L-BFGS. Features are
standardised first; the scale is folded back into w so that scoring stays one dot product.
One code path for every gripper: only the labels differ. Training adds a pointwise term across
images (`fit_ranker`'s `pointwise`), so that scores also mean something from one image to another.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np


def platt_probability(platt: tuple[float, float], score: float | np.ndarray) -> np.ndarray:
    """sigmoid(a s + b): the probability of success that a Platt pair (a, b) gives a score."""
    a, b = platt
    return 1.0 / (1.0 + np.exp(-(a * np.asarray(score) + b)))


@dataclass(frozen=True)
class RankModel:
    """A trained ranker: score = x . weights + bias (the bias only shifts scores for calibration)."""

    weights: np.ndarray  # (features,) on raw features
    bias: float
    platt: tuple[float, float] = (1.0, 0.0)  # P(success | score s) = sigmoid(a s + b)

    def score(self, x: np.ndarray) -> np.ndarray:
        """Scores (N,) of feature rows (N, features)."""
        return x @ self.weights + self.bias

    def confidence(self, score: float | np.ndarray) -> np.ndarray:
        """Calibrated probability that a grasp with this score succeeds."""
        return platt_probability(self.platt, score)

    def save(self, path: Path, meta: dict | None = None) -> None:
        np.savez_compressed(path, weights=self.weights, bias=self.bias, platt=np.array(self.platt),
                            meta=np.array(repr(meta or {})))

    @staticmethod
    def load(path: Path) -> RankModel:
        with np.load(path, allow_pickle=False) as data:
            weights, bias, platt = data["weights"], float(data["bias"]), data["platt"]
        if weights.ndim != 1 or not np.all(np.isfinite(weights)):
            raise ValueError(f"{path}: the ranker's weights are not a finite vector")
        return RankModel(weights.astype(np.float64), bias, (float(platt[0]), float(platt[1])))


def pairs(labels: np.ndarray, groups: np.ndarray) -> np.ndarray:
    """Index pairs (P, 2) (better, worse) of rows with different labels in the same group."""
    out = []
    for g in np.unique(groups):
        idx = np.flatnonzero(groups == g)
        for i in idx:
            worse = idx[labels[idx] < labels[i]]
            out.extend((i, j) for j in worse)
    return np.array(out, dtype=int).reshape(-1, 2)


def fit_ranker(x: np.ndarray, labels: np.ndarray, groups: np.ndarray, c: float = 0.1,
               pointwise: float = 0.0) -> RankModel:
    """Train the RankSVM on feature rows x (N, F), labels (N,) (higher is better) and query groups (N,).

    pointwise > 0 adds, across all images, a squared hinge that puts good rectangles above a common
    threshold and bad ones below it (combined ranking and regression, Sculley 2010), weighted so that
    pointwise = 1 weighs it like the pairs. Pairs alone only order rectangles within an image, so their
    scores mean nothing from one image to the next; the choice of gripper compares best scores across
    grippers and images, and needs that threshold."""
    mean = x.mean(axis=0)
    std = np.maximum(x.std(axis=0), 1e-3)
    z = (x - mean) / std
    p = pairs(labels, groups)
    if len(p) == 0:
        raise ValueError("no pairs to rank: every image needs a good and a bad rectangle")
    diff = z[p[:, 0]] - z[p[:, 1]]
    sign = np.where(labels > 0, 1.0, -1.0)
    c_point = c * pointwise * len(p) / len(labels)

    def objective(wb: np.ndarray) -> tuple[float, np.ndarray]:
        w, b = wb[:-1], wb[-1]
        slack = np.maximum(0.0, 1.0 - diff @ w)
        loss = 0.5 * w @ w + c * float(slack @ slack)
        grad = np.append(w - 2.0 * c * (slack @ diff), 0.0)
        if c_point > 0:
            margin = np.maximum(0.0, 1.0 - sign * (z @ w + b))
            loss += c_point * float(margin @ margin)
            grad -= 2.0 * c_point * np.append((margin * sign) @ z, (margin * sign).sum())
        return loss, grad

    from scipy.optimize import minimize  # fitting only: the planner's runtime scores without scipy (0.45 s to import)

    result = minimize(objective, np.zeros(x.shape[1] + 1), jac=True, method="L-BFGS-B", options={"maxiter": 500})
    w = result.x[:-1] / std
    return RankModel(w, float(result.x[-1] - mean @ w))


def pairwise_accuracy(model: RankModel, x: np.ndarray, labels: np.ndarray, groups: np.ndarray) -> float:
    """Share of (good, bad) pairs in the same image that the model orders right."""
    p = pairs(labels, groups)
    if len(p) == 0:
        return float("nan")
    s = model.score(x)
    return float(np.mean(s[p[:, 0]] > s[p[:, 1]]))


def score_auc(scores: np.ndarray, success: np.ndarray) -> float:
    """Probability that a random success outscores a random failure, across all images (nan without both)."""
    s, y = np.asarray(scores, float), np.asarray(success) > 0
    pos, neg = s[y], s[~y]
    if not len(pos) or not len(neg):
        return float("nan")
    return float(np.mean(pos[:, None] > neg[None, :]) + 0.5 * np.mean(pos[:, None] == neg[None, :]))


def fit_platt(scores: np.ndarray, success: np.ndarray) -> tuple[float, float]:
    """Platt scaling: (a, b) of sigmoid(a s + b), a >= 0, fitted to outcomes by maximum likelihood (lightly regularised)."""
    s = np.asarray(scores, float)
    y = np.asarray(success, float)
    scale = max(float(s.std()), 1e-6)

    def nll(ab: np.ndarray) -> tuple[float, np.ndarray]:
        t = ab[0] * s / scale + ab[1]
        p = 1.0 / (1.0 + np.exp(-t))
        eps = 1e-9
        loss = -np.sum(y * np.log(p + eps) + (1 - y) * np.log(1 - p + eps)) + 0.01 * ab @ ab
        grad_t = p - y
        return float(loss), np.array([grad_t @ (s / scale), grad_t.sum()]) + 0.02 * ab

    # a >= 0: a higher score never means a less likely grasp (small calibration sets can say otherwise)
    from scipy.optimize import minimize

    ab = minimize(nll, np.zeros(2), jac=True, method="L-BFGS-B", bounds=[(0.0, None), (None, None)]).x
    return float(ab[0] / scale), float(ab[1])
