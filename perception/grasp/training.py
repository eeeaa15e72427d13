"""Training the per-gripper rankers, their calibration, and the shipped weights.

Images are split by object: a fifth of the training objects is held out to choose the SVM's C,
to fit the Platt calibration of the gripper choice, and to measure the rectangle metric. The
evaluation objects (random_urdfs 500 to 699) never reach this module.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from perception.grasp.features import FEATURES
from perception.grasp.ranker import RankModel, fit_platt, fit_ranker, pairwise_accuracy, score_auc

WEIGHTS_DIR = Path(os.environ.get("GRIPCELL_PLANNER_WEIGHTS", Path(__file__).parent / "weights"))  # tests override
HELD_OUT_FILE = "held_out.npz"  # the held-out label images, shipped with the rankers (regression set, rectangle metric)
C_GRID = (3e-6, 1e-5, 3e-5, 1e-4, 3e-4, 1e-3, 3e-3, 1e-2)  # RankSVM C values tried on the held-out objects
POINTWISE = 1.0  # weight of the across-image term (ranker.fit_ranker): on the held-out training objects it raises
# the AUC of scores across images from 0.644 to 0.784 (jamming) and 0.622 to 0.698 (parallel) for 0.018 and 0.009
# of within-image pairwise accuracy (`gripcell train planner --data data/planner --pointwise 0` gives the former);
# the choice of gripper compares scores across images


class PlannerWeightsError(ValueError):
    """The shipped ranker weights are missing, corrupt or do not match the manifest."""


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


def save_weights(models: dict[str, RankModel], metrics: dict, commands: list[str], out: Path = WEIGHTS_DIR) -> None:
    """Write each gripper's ranker and a manifest with checksums, the commands and the metrics."""
    out.mkdir(parents=True, exist_ok=True)
    files = {}
    for name, model in models.items():
        path = out / f"ranker_{name}.npz"
        model.save(path)
        files[path.name] = hashlib.sha256(path.read_bytes()).hexdigest()
    manifest = {"commands": commands, "features": FEATURES, "files": files, "metrics": metrics}
    (out / "manifest.json").write_text(json.dumps(manifest, indent=1))


def record_in_manifest(key: str, metrics: dict, command: str, replaces: str, folder: Path = WEIGHTS_DIR) -> None:
    """Put `metrics` under the manifest's metrics[key] and `command` among its commands, in place of those that
    start with `replaces`; the rankers and their checksums stay as they are."""
    manifest = load_manifest(folder)
    manifest["commands"] = [c for c in manifest["commands"] if not c.startswith(replaces)] + [command]
    manifest["metrics"][key] = metrics
    (folder / "manifest.json").write_text(json.dumps(manifest, indent=1))


def held_out_objects(folder: Path = WEIGHTS_DIR) -> list[str]:
    """The objects the rankers were not trained on (their training's held-out split), sorted.

    PlannerWeightsError if the manifest does not name them."""
    try:
        metrics = load_manifest(folder)["metrics"]
        return sorted(set().union(*(metrics[g]["val_objects"] for g in metrics if "val_objects" in metrics[g])))
    except (KeyError, TypeError) as err:
        raise PlannerWeightsError(f"{folder / 'manifest.json'}: no held-out objects ({err})") from None


def load_manifest(folder: Path = WEIGHTS_DIR) -> dict:
    """The rankers' manifest (checksums, commands, metrics); PlannerWeightsError if it cannot be read."""
    path = folder / "manifest.json"
    try:
        manifest = json.loads(path.read_text())
    except (OSError, ValueError) as err:
        raise PlannerWeightsError(f"{path}: cannot read the planner's manifest ({err})") from None
    if not isinstance(manifest, dict):
        raise PlannerWeightsError(f"{path}: cannot read the planner's manifest (not an object)")
    return manifest


def load_weights(grippers: tuple[str, ...], folder: Path = WEIGHTS_DIR) -> dict[str, RankModel]:
    """The shipped rankers, checked against the manifest; PlannerWeightsError names what is wrong."""
    manifest_path = folder / "manifest.json"
    files = load_manifest(folder).get("files")
    if not isinstance(files, dict):
        raise PlannerWeightsError(f"{manifest_path}: cannot read the planner's manifest (no 'files')")
    models = {}
    for name in grippers:
        path = folder / f"ranker_{name}.npz"
        if path.name not in files:
            raise PlannerWeightsError(f"{manifest_path}: no ranker for gripper {name!r}")
        try:
            digest = hashlib.sha256(path.read_bytes()).hexdigest()
        except OSError:
            raise PlannerWeightsError(f"{path}: missing (run `gripcell train planner --data data/planner`)") from None
        if digest != files[path.name]:
            raise PlannerWeightsError(f"{path}: checksum does not match the manifest (corrupt or replaced)")
        try:
            model = RankModel.load(path)
        except (OSError, ValueError, KeyError) as err:
            raise PlannerWeightsError(f"{path}: corrupt ranker ({err})") from None
        if model.weights.shape != (FEATURES,):
            raise PlannerWeightsError(f"{path}: {model.weights.shape[0]} weights, expected {FEATURES}")
        models[name] = model
    return models
