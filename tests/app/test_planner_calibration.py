"""`gripcell calibrate planner`: the gripper choice's confidence refitted on top picks tried in the cell."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from app.planner.calibration import cross_validated, gripper_fit, write_calibration
from perception.grasp.ranker import fit_platt
from perception.grasp.weights import WEIGHTS_DIR, load_weights
from tests.app.test_cli import _one_line_exit_2, gripcell
from tests.conftest import HANG_GUARD_S


def _sigmoid(t: np.ndarray) -> np.ndarray:
    return 1.0 / (1.0 + np.exp(-t))


def test_the_refit_matches_the_held_rate_of_top_picks_where_the_old_fit_overstated_it() -> None:
    rng = np.random.default_rng(3)
    s = rng.normal(1.0, 0.3, 400)
    held = rng.random(400) < _sigmoid(3.0 * (s - 1.0) + 1.0)  # about 0.72 held
    picks = [{"score": float(a), "held": bool(h), "confidence": 0.9} for a, h in zip(s, held)]
    (a, b), m = gripper_fit(picks)
    assert abs(a - 3.0) < 1.0 and abs(b + 2.0) < 1.0  # sigmoid(3 s - 2)
    assert abs(m["mean_confidence_after_cv"] - held.mean()) < 0.03
    assert m["log_loss_after_cv"] < m["log_loss_before"] and m["brier_after_cv"] < m["brier_before"]
    assert 0.6 < m["top_score_auc"] < 0.9  # higher scores held more often, not perfectly


def test_picks_that_all_held_give_a_flat_calibration_at_the_rule_of_succession() -> None:
    """A gripper that placed every pick cannot show how its score bears on success: the confidence is the rate,
    (placed + 1) / (picks + 2), the same for every score, and no AUC is claimed."""
    picks = [{"score": float(v), "held": True, "confidence": 0.7} for v in np.linspace(0.0, 2.0, 12)]
    (a, b), m = gripper_fit(picks)
    assert a == 0.0 and abs(_sigmoid(np.array(b)) - 13 / 14) < 1e-9
    assert m["top_score_auc"] is None and m["held_rate"] == 1.0
    assert abs(m["mean_confidence_after_cv"] - 13 / 14) < 1e-9


def test_a_score_that_falls_with_success_is_not_read_backwards() -> None:
    s = np.linspace(0, 1, 50)
    a, b = fit_platt(s, s < 0.5)  # in a small set a higher score held less often
    assert a == 0.0 and abs(_sigmoid(np.array(b)) - 0.5) < 0.05  # flat: the base rate, never a falling curve


def test_cross_validated_probabilities_come_from_the_other_folds() -> None:
    s = np.r_[np.zeros(20), np.ones(20)]
    y = np.r_[np.zeros(20), np.ones(20)]
    p = cross_validated(s, y)
    assert p.shape == (40,) and (p[s == 1] > 0.5).all() and (p[s == 0] < 0.5).all()


def test_writing_the_calibration_keeps_the_weights_and_the_manifest_valid(tmp_path: Path) -> None:
    folder = tmp_path / "weights"
    shutil.copytree(WEIGHTS_DIR, folder)
    before = load_weights(("jamming", "parallel"), folder)
    write_calibration({"jamming": (2.0, -0.5), "parallel": (1.0, 0.25)}, {"jamming": {"picks": 9}},
                      "gripcell calibrate planner --poses 5", folder)
    after = load_weights(("jamming", "parallel"), folder)  # checksums match the rewritten manifest
    assert after["jamming"].platt == (2.0, -0.5) and after["parallel"].platt == (1.0, 0.25)
    assert np.array_equal(after["jamming"].weights, before["jamming"].weights)
    manifest = json.loads((folder / "manifest.json").read_text())
    assert manifest["commands"][-1] == "gripcell calibrate planner --poses 5"
    assert manifest["metrics"]["calibration"] == {"jamming": {"picks": 9}}
    assert manifest["metrics"]["jamming"]["val_objects"]  # the training metrics are kept
    write_calibration({"jamming": (1.0, 0.0), "parallel": (1.0, 0.0)}, {}, "gripcell calibrate planner --poses 3", folder)
    commands = json.loads((folder / "manifest.json").read_text())["commands"]
    assert sum(c.startswith("gripcell calibrate planner") for c in commands) == 1  # replaced, not appended


@pytest.mark.slow  # 40 s here: CI's slow step runs it
def test_calibrate_tries_top_picks_of_held_out_training_objects_in_the_cell(tmp_path: Path) -> None:
    folder = tmp_path / "weights"
    shutil.copytree(WEIGHTS_DIR, folder)
    env = {**os.environ, "GRIPCELL_PLANNER_WEIGHTS": str(folder)}
    proc = subprocess.run([sys.executable, "-m", "app.cli", "calibrate", "planner", "--objects", "6", "--poses", "2",
                           "--out", str(tmp_path), "--json"], capture_output=True, text=True, env=env, timeout=HANG_GUARD_S)
    assert proc.returncode == 0, proc.stderr
    assert "[12/12]" in proc.stderr  # progress per pose
    metrics = json.loads(proc.stdout)
    report = json.loads((tmp_path / "calibration.json").read_text())
    held_out = set(json.loads((WEIGHTS_DIR / "manifest.json").read_text())["metrics"]["jamming"]["val_objects"])
    assert {p["object"] for p in report["poses"]} <= held_out  # never the evaluation set
    for g in ("jamming", "parallel"):
        picks = [p[g] for p in report["poses"] if p[g]]
        assert metrics[g]["picks"] == len(picks) >= 10  # a gripper that can take none of a pose has no pick there
        assert metrics[g]["held_rate"] == np.mean([p["held"] for p in picks])
        assert load_weights((g,), folder)[g].platt == tuple(metrics[g]["platt"])
    assert (tmp_path / "calibration.png").stat().st_size > 10_000

    # a third pose per object: the first two come from the report, only the new ones are tried
    again = subprocess.run([sys.executable, "-m", "app.cli", "calibrate", "planner", "--objects", "6", "--poses", "3",
                            "--reuse", str(tmp_path / "calibration.json"), "--out", str(tmp_path / "b"),
                            "--dry-run", "--json"], capture_output=True, text=True, env=env, timeout=HANG_GUARD_S)
    assert again.returncode == 0, again.stderr
    assert "12 of 18 poses reused" in again.stderr and "[6/6]" in again.stderr and "[7/" not in again.stderr
    extended = json.loads((tmp_path / "b" / "calibration.json").read_text())
    assert json.loads(again.stdout)["jamming"]["picks"] >= 15
    before = {(p["object"], p["trial"]): p for p in report["poses"]}
    for p in extended["poses"]:
        if p["trial"] < 2:
            assert all(p[g] == before[p["object"], p["trial"]][g] or p[g]["score"] == before[p["object"], p["trial"]][g]["score"]
                       for g in ("jamming", "parallel"))
    assert {p["trial"] for p in extended["poses"]} == {0, 1, 2}


@pytest.mark.slow  # among the default run's longest (33 to 53 s beside an evaluation): CI's slow step runs it
def test_calibrate_refuses_to_reuse_poses_of_other_rankers(tmp_path: Path) -> None:
    other = tmp_path / "calibration.json"
    other.write_text(json.dumps({"rankers_digest": "0" * 64, "hold_s": 15.0, "poses": []}))
    _one_line_exit_2(gripcell("calibrate", "planner", "--reuse", str(other)), "made with other rankers")
    from app.planner.calibration import rankers_digest

    shipped = rankers_digest(load_weights(("jamming", "parallel")))
    other.write_text(json.dumps({"rankers_digest": shipped, "hold_s": 15.0, "poses": []}))  # a grasp-and-hold report
    _one_line_exit_2(gripcell("calibrate", "planner", "--reuse", str(other)), "tried as grasp and hold")
    other.write_text("{not json")
    _one_line_exit_2(gripcell("calibrate", "planner", "--reuse", str(other)), "not a calibration report")


def test_calibrate_bad_input_is_one_line() -> None:
    _one_line_exit_2(gripcell("calibrate", "planner", "--poses", "0"), "--poses: expected a whole number in [1, 100]")
    _one_line_exit_2(gripcell("calibrate", "planner", "--objects", "-1"), "--objects: expected a whole number in [0, 10000]")
