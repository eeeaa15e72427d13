"""The shipped rankers on their held-out label images, and the bad-weights errors."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from app.planner.data import GRIPPER_NAMES, label_set, unpack_images
from perception.grasp.ranker import pairwise_accuracy
from perception.grasp.weights import HELD_OUT_FILE, WEIGHTS_DIR, PlannerWeightsError, load_weights


@pytest.mark.slow  # 45 s here: CI's slow step runs it
def test_shipped_rankers_order_held_out_rectangles_as_recorded():
    manifest = json.loads((WEIGHTS_DIR / "manifest.json").read_text())
    images = unpack_images(WEIGHTS_DIR / HELD_OUT_FILE)
    assert len(images) == manifest["metrics"]["held_out"]["images"] >= 30
    assert {str(d["object"]) for d in images} <= set(manifest["metrics"]["jamming"]["val_objects"])  # never trained on
    models = load_weights(GRIPPER_NAMES)
    data = label_set(images)
    for k, name in enumerate(GRIPPER_NAMES):
        rows = (data.gripper == k) & (data.tried == 1)
        acc = pairwise_accuracy(models[name], data.features[rows], data.held[rows], data.image[rows])
        assert acc == pytest.approx(manifest["metrics"]["held_out"][name], abs=1e-6)  # no silent regression
        assert acc > 0.6  # and well above chance (0.5) on objects it never trained on


def test_a_corrupt_held_out_set_is_named(tmp_path):
    path = tmp_path / HELD_OUT_FILE
    path.write_bytes(b"garbage")
    with pytest.raises(ValueError, match="corrupt held-out label set"):
        unpack_images(path)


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


def test_packed_held_out_images_round_trip_with_their_metrics(tmp_path):
    from app.planner.commands import write_held_out

    images = unpack_images(WEIGHTS_DIR / HELD_OUT_FILE)[:3]
    path = tmp_path / HELD_OUT_FILE
    metrics = write_held_out(images, load_weights(GRIPPER_NAMES), path)
    again = unpack_images(path)
    assert len(again) == 3 and metrics["images"] == 3
    for a, b in zip(images, again):
        assert a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)
    for name in GRIPPER_NAMES:
        assert 0.0 <= metrics[name] <= 1.0
        assert metrics["rectangle"][name]["images"] <= 3
