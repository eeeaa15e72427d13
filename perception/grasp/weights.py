"""The planner's shipped weights: each gripper's ranker file and the manifest that checks them.

The manifest holds each ranker's SHA-256, the commands that made it and the metrics it gave
(among them the held-out objects of its training). Runtime loads the rankers from here; training
(`perception.grasp.training`) fits them and `gripcell train planner` saves them through here.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

from perception.grasp.features import FEATURES
from perception.grasp.ranker import RankModel

WEIGHTS_DIR = Path(os.environ.get("GRIPCELL_PLANNER_WEIGHTS", Path(__file__).parent / "weights"))  # tests override
HELD_OUT_FILE = "held_out.npz"  # the held-out label images, shipped with the rankers (regression set, rectangle metric)


class PlannerWeightsError(ValueError):
    """The shipped ranker weights are missing, corrupt or do not match the manifest."""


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
