"""Planner labels from the cell: rectangles tried per gripper, saved per image, resumed, read back."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from app.planner.data import GRIPPER_NAMES, collect_labels, load_labels


@pytest.mark.slow  # CI's slow step runs it (the default run stays under 6 minutes)
def test_collect_labels_tries_rectangles_per_gripper_saves_them_and_resumes(tmp_path: Path) -> None:
    lines: list[str] = []
    trials = {"jamming": 2, "parallel": 3}
    report = collect_labels(["random_urdfs/001/001.urdf"], 2, trials, 0.5, tmp_path, 2, lines.append)
    assert report["images"] == 2 and len(list(tmp_path.glob("*.npz"))) == 2
    assert len(lines) == 2 and lines[-1].startswith("[2/2] random_urdfs/001/001.urdf pose")  # progress per image
    data = load_labels(tmp_path)
    for g, name in enumerate(GRIPPER_NAMES):
        tried = (data.gripper == g) & (data.tried == 1)
        assert tried.sum() == 2 * trials[name]  # each image: the asked number of trials
        assert ((data.gripper == g) & (data.tried == 0)).sum() == 2 * 5  # and the seed protocol's 5 random bad
        assert report["good"][name] == int(data.held[tried].sum())
    assert data.features.shape[0] == len(data.held) and np.isfinite(data.features).all()
    again = collect_labels(["random_urdfs/001/001.urdf"], 2, trials, 0.5, tmp_path, 1, lines.append)
    assert again["images"] == 0 and "had it" in lines[-1]  # a rerun resumes: nothing is relabelled
    damaged = sorted(tmp_path.glob("*.npz"))[0]
    damaged.write_bytes(damaged.read_bytes()[: damaged.stat().st_size // 2])  # a copy cut short
    lines.clear()
    third = collect_labels(["random_urdfs/001/001.urdf"], 2, trials, 0.5, tmp_path, 1, lines.append)
    assert third["images"] == 1 and any("labelled again" in line and "corrupt" in line for line in lines), lines
    assert len(load_labels(tmp_path).held) == len(data.held) and not list(tmp_path.glob("*.tmp"))
