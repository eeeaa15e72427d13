"""The shipped rankers on their held-out quick set, and the bad-weights errors."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from app.planner_data import GRIPPER_NAMES, TABLE_RGB
from perception.grasp import planner
from perception.grasp.ranker import pairwise_accuracy
from perception.grasp.rect import GraspRect
from perception.grasp.training import WEIGHTS_DIR, PlannerWeightsError, load_weights
from sim_cell.interface import CameraFrame, Pose


def _quick_set() -> list[dict]:
    with np.load(WEIGHTS_DIR / "quick_set.npz") as d:
        keys = {k.rsplit("_", 1)[0] for k in d.files if k != "count"}
        return [{k: d[f"{k}_{i}"] for k in keys} for i in range(int(d["count"]))]


def test_shipped_rankers_order_held_out_rectangles_as_recorded():
    manifest = json.loads((WEIGHTS_DIR / "manifest.json").read_text())
    models = load_weights(GRIPPER_NAMES)
    images = _quick_set()
    assert len(images) >= 6
    feats, held, gripper, image = [], [], [], []
    for i, img in enumerate(images):
        p = img["pose"]
        frame = CameraFrame(img["rgb"], img["depth"], 0.0, Pose(tuple(p[:3]), tuple(p[3:])), img["intrinsics"])
        scene = planner.prepare(frame, TABLE_RGB)
        tried = img["tried"] == 1
        feats.append(scene.features.of([GraspRect(*r) for r in img["rects"][tried]]))
        held.append(img["held"][tried])
        gripper.append(img["gripper"][tried])
        image.append(np.full(int(tried.sum()), i))
    x, y, g, im = (np.concatenate(v) for v in (feats, held, gripper, image))
    for k, name in enumerate(GRIPPER_NAMES):
        rows = g == k
        acc = pairwise_accuracy(models[name], x[rows], y[rows], im[rows])
        assert acc == pytest.approx(manifest["metrics"]["quick"][name], abs=1e-6)  # no silent regression
        assert acc > 0.6  # and well above chance (0.5) on objects it never trained on


def test_missing_or_corrupt_weights_are_named(tmp_path):
    folder = tmp_path / "w"
    shutil.copytree(WEIGHTS_DIR, folder)
    (folder / "ranker_jamming.npz").write_bytes(b"garbage")
    with pytest.raises(PlannerWeightsError, match="checksum"):
        load_weights(GRIPPER_NAMES, folder)
    (folder / "ranker_jamming.npz").unlink()
    with pytest.raises(PlannerWeightsError, match="missing"):
        load_weights(GRIPPER_NAMES, folder)
    (folder / "manifest.json").write_text("{")
    with pytest.raises(PlannerWeightsError, match="manifest"):
        load_weights(GRIPPER_NAMES, folder)
