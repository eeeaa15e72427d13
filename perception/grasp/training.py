"""Training the per-gripper rankers and their calibration (the weights' files: `perception.grasp.weights`).

Images are split by object: a fifth of the training objects is held out to choose the SVM's C,
to fit the Platt calibration of the gripper choice, and to measure the rectangle metric. The
evaluation objects (random_urdfs 500 to 699) never reach this module.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from perception.grasp.ranker import RankModel, fit_platt, fit_ranker, pairwise_accuracy, score_auc

C_GRID = (3e-6, 1e-5, 3e-5, 1e-4, 3e-4, 1e-3, 3e-3, 1e-2)  # RankSVM C values tried on the held-out objects
POINTWISE = 1.0  # weight of the across-image term (ranker.fit_ranker): on the held-out training objects it raises
# the AUC of scores across images from 0.644 to 0.784 (jamming) and 0.622 to 0.698 (parallel) for 0.018 and 0.009
# of within-image pairwise accuracy (`gripcell train planner --data data/planner --pointwise 0` gives the former);
# the choice of gripper compares scores across images


@dataclass(frozen=True)
class Labels:
    """Labelled rectangles of one gripper."""

    features: np.ndarray  # (N, 938)
    held: np.ndarray  # (N,) 1 held, 0 not
    tried: np.ndarray  # (N,) 1 tried in the cell, 0 a random rectangle taken as bad (the seed's protocol)
    image: np.ndarray  # (N,) image index
    objects: list[str]  # per image


def protocol_rows(labels: Labels, protocol: str, rng: np.random.Generator) -> np.ndarray:
    """Row indices of a protocol: 'trials' (every tried rectangle) or 'seed' (3 good tried and 5 random bad per image)."""
    if protocol == "trials":
        return np.flatnonzero(labels.tried == 1)
    rows = []
    for i in np.unique(labels.image):
        mine = labels.image == i
        good = np.flatnonzero(mine & (labels.tried == 1) & (labels.held == 1))
        bad = np.flatnonzero(mine & (labels.tried == 0))
        rows.extend(rng.permutation(good)[:3])
        rows.extend(bad[:5])
    return np.array(sorted(rows), dtype=int)


def split_by_object(objects: list[str], holdout: float = 0.2, seed: int = 0) -> set[str]:
    """The held-out objects: a fixed fifth, chosen by a seeded draw over the distinct names."""
    names = sorted(set(objects))
    rng = np.random.default_rng(seed)
    return set(rng.choice(names, size=max(1, int(round(holdout * len(names)))), replace=False))


def train_gripper(labels: Labels, protocol: str, seed: int = 0, pointwise: float = POINTWISE) -> tuple[RankModel, dict]:
    """A calibrated ranker for one gripper and its held-out metrics (pointwise: see `fit_ranker`)."""
    rng = np.random.default_rng(seed)
    rows = protocol_rows(labels, protocol, rng)
    held_out = split_by_object(labels.objects, seed=seed)
    is_val = np.array([labels.objects[i] in held_out for i in labels.image])
    train, val = rows[~is_val[rows]], np.flatnonzero(is_val & (labels.tried == 1))
    x, y, g = labels.features, labels.held, labels.image
    best = None
    for c in C_GRID:
        model = fit_ranker(x[train], y[train], g[train], c, pointwise=pointwise)
        acc = pairwise_accuracy(model, x[val], y[val], g[val])
        if best is None or acc > best[1]:
            best = (c, acc, model)
    c, val_acc, model = best
    scores = model.score(x[val])
    platt = fit_platt(scores, y[val])
    model = RankModel(model.weights, model.bias, platt)
    metrics = {
        "protocol": protocol, "pointwise": pointwise, "c": c, "train_rows": int(len(train)), "val_rows": int(len(val)),
        "train_images": int(len(np.unique(g[train]))), "val_images": int(len(np.unique(g[val]))),
        "val_objects": sorted(held_out),
        "train_pairwise_accuracy": pairwise_accuracy(model, x[train], y[train], g[train]),
        "val_pairwise_accuracy": val_acc,
        "val_auc": score_auc(scores, y[val]),
        "val_success_rate": float(y[val].mean()) if len(val) else float("nan"),
    }
    return model, metrics
