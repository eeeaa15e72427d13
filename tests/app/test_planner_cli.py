"""The planner from the command line: plan, run --gripper auto, eval planner, bad input."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from app.run.inspect_rrd import read_recording, summarise
from perception.grasp.weights import WEIGHTS_DIR
from tests.app.test_cli import _one_line_exit_2, gripcell
from tests.conftest import HANG_GUARD_S


def test_plan_draws_the_top_rectangles_of_both_grippers_and_records_them(tmp_path: Path) -> None:
    png, rrd = tmp_path / "plan.png", tmp_path / "plan.rrd"
    proc = gripcell("plan", "--object", "shape-T-eval", "--out", str(png), "--record", str(rrd), "--json")
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout)
    assert result["chosen"] in ("jamming", "parallel")
    confidence = {g: v["confidence"] for g, v in result["grippers"].items()}
    assert result["chosen"] == max(confidence, key=confidence.get)  # the choice is the more confident gripper
    for g in ("jamming", "parallel"):
        ranked_by = [r["ranked_by"] for r in result["grippers"][g]["rects"]]  # the neighbourhood-averaged score
        assert len(ranked_by) == 5 and ranked_by == sorted(ranked_by, reverse=True)
    assert result["plan_s"] > 0.0  # timed and reported; how fast is `gripcell eval planner`'s figure, not a test's
    assert png.stat().st_size > 10_000
    data = read_recording(rrd)
    assert {"cameras/overhead/rgb", "cameras/overhead/rgb/jamming", "cameras/overhead/rgb/parallel"} <= set(data)


def test_run_auto_picks_a_gripper_then_picks_and_places_with_the_arm(tmp_path: Path) -> None:
    rrd = tmp_path / "pick.rrd"
    proc = gripcell("run", "--gripper", "auto", "--object", "shape-brick-eval", "--record", str(rrd), "--json")
    result = json.loads(proc.stdout)
    assert result["chosen_by"] == "planner" and result["gripper"] == max(result["confidence"], key=result["confidence"].get)
    assert proc.returncode == 0 and result["outcome"] == "success", result["reason"]
    assert not result["dropped"] and result["placed_error_m"] < 0.03
    assert {"hold", "transport", "place", "release"} <= set(result["states"])
    summary = summarise(rrd)  # `gripcell inspect` reads it
    assert summary.outcome == "success" and summary.states.get("hold", 0.0) >= 0.4  # the grip settled for settle_s


@pytest.mark.slow  # CI's slow step runs it (the default run stays under 6 minutes)
def test_planner_bad_input_is_one_line(tmp_path: Path) -> None:
    _one_line_exit_2(gripcell("plan", "--object", "unicorn"), "unknown object 'unicorn'")
    _one_line_exit_2(gripcell("plan", "--object", "shape-L-eval", "--gripper", "suction"), "unknown gripper 'suction'")
    _one_line_exit_2(gripcell("run", "--gripper", "suction"), "unknown gripper 'suction'")
    _one_line_exit_2(gripcell("run", "--gripper", "auto", "--force-limit", "-1"), "field 'grasp.force_limit_n': got -1.0")
    _one_line_exit_2(gripcell("train", "planner", "--data", str(tmp_path)), "no label files")
    _one_line_exit_2(gripcell("train", "planner", "--data", str(tmp_path), "--pointwise", "-1"),
                     "argument --pointwise: expected a number in [0, 1e+06], got -1")
    broken = tmp_path / "weights"
    shutil.copytree(WEIGHTS_DIR, broken)
    (broken / "ranker_parallel.npz").write_bytes(b"not a ranker")
    env = {**os.environ, "GRIPCELL_PLANNER_WEIGHTS": str(broken)}
    proc = subprocess.run([sys.executable, "-m", "app.cli", "plan", "--object", "shape-L-eval"], capture_output=True,
                          text=True, env=env, timeout=HANG_GUARD_S)
    _one_line_exit_2(proc, "checksum does not match")
    (broken / "ranker_parallel.npz").unlink()
    proc = subprocess.run([sys.executable, "-m", "app.cli", "run", "--gripper", "auto"], capture_output=True, text=True,
                          env=env, timeout=HANG_GUARD_S)
    _one_line_exit_2(proc, "missing")


@pytest.mark.slow  # CI's slow step runs it
def test_eval_planner_json_has_the_keys_and_writes_the_report(tmp_path: Path) -> None:
    proc = gripcell("eval", "planner", "--objects", "1", "--trials", "1", "--hold-s", "1", "--no-shapes",
                    "--workers", "1", "--out", str(tmp_path), "--json", "--against", "reports/planner/planner.json")
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout)
    keys = ("jamming_learning_gh", "jamming_centroid_gh", "parallel_learning_gh", "auto_gh", "always_jamming_gh",
            "always_parallel_gh", "rectangle_accuracy", "plan_time_s")
    assert set(keys) <= set(result)
    for k in keys[:6]:
        assert result[k] in (0.0, 100.0)  # one pose: held or not
    assert result["always_jamming_gh"] == result["jamming_learning_gh"]
    margins = result["by_category"]  # one pose, one category: the seed's average is that pose's difference
    assert margins["jamming_learning_minus_centroid"] == result["jamming_learning_gh"] - result["jamming_centroid_gh"]
    assert result["plan_time_s"] > 0  # timed (its speed is the report's figure, not a test's)
    assert "[1/1] random_urdfs/500/500.urdf" in proc.stderr  # progress per pose
    pose = json.loads((tmp_path / "planner.json").read_text())["pose_results"][0]
    for method, row in pose["methods"].items():  # each method ran as a grasp-and-hold through the one loop
        assert row["gh"] == ("held lifted" in row["reason"]), (method, row["reason"])
    shipped = json.loads(Path("reports/planner/planner.json").read_text())["pose_results"]
    then = next(p for p in shipped if (p["object"], p["trial"]) == ("random_urdfs/500/500.urdf", 0))
    assert result["against"]["poses"] == 1
    assert result["against"]["earlier"]["jamming_learning_gh"] == 100.0 * then["methods"]["jamming_learning"]["gh"]
    for name in ("planner.md", "planner.json", "planner.png", "planner.rrd", "examples.png"):
        assert (tmp_path / name).stat().st_size > 0
    # the rectangle metric on the held-out images shipped with the rankers, as recorded when they were packed
    recorded = json.loads((WEIGHTS_DIR / "manifest.json").read_text())["metrics"]["held_out"]["rectangle"]
    assert result["rectangle_accuracy"] == pytest.approx(recorded["mean"], abs=1e-9)
    assert result["rectangle"]["jamming"]["images"] >= 10 and result["rectangle"]["parallel"]["images"] >= 10


@pytest.mark.slow  # among the default run's longest (33 to 53 s beside an evaluation): CI's slow step runs it
def test_eval_planner_names_a_label_folder_it_cannot_use_before_the_long_part(tmp_path: Path) -> None:
    proc = gripcell("eval", "planner", "--objects", "200", "--labels", str(tmp_path / "none"), "--out", str(tmp_path))
    _one_line_exit_2(proc, "no label files")
    (tmp_path / "labels").mkdir()
    (tmp_path / "labels" / "x_p0.npz").write_bytes(b"garbage")
    proc = gripcell("eval", "planner", "--objects", "200", "--labels", str(tmp_path / "labels"), "--out",
                    str(tmp_path))
    _one_line_exit_2(proc, "corrupt label file")
    (tmp_path / "old.json").write_text('{"pose_results": [{"object": "x"}]}')
    proc = gripcell("eval", "planner", "--objects", "200", "--against", str(tmp_path / "old.json"), "--out",
                    str(tmp_path))
    _one_line_exit_2(proc, "not a planner report with pose results")


@pytest.mark.slow  # CI's slow step runs it (the default run stays under 6 minutes)
def test_collect_held_out_labels_the_held_out_objects_and_packs_them_with_the_rankers(tmp_path: Path) -> None:
    from app.planner.data import unpack_images

    weights = tmp_path / "weights"
    shutil.copytree(WEIGHTS_DIR, weights)
    manifest = json.loads((weights / "manifest.json").read_text())
    for g in ("jamming", "parallel"):  # one held-out object keeps the test short
        manifest["metrics"][g]["val_objects"] = ["shape-T-2"]
    (weights / "manifest.json").write_text(json.dumps(manifest))
    rankers = {p.name: p.read_bytes() for p in weights.glob("ranker_*.npz")}
    env = {**os.environ, "GRIPCELL_PLANNER_WEIGHTS": str(weights)}
    proc = subprocess.run([sys.executable, "-m", "app.cli", "collect", "planner", "--held-out", "--poses", "1",
                           "--trials", "2", "--parallel-trials", "2", "--hold-s", "0.5", "--workers", "1",
                           "--out", str(tmp_path / "labels"), "--json"], capture_output=True, text=True, env=env,
                          timeout=HANG_GUARD_S)
    assert proc.returncode == 0, proc.stderr
    images = unpack_images(weights / "held_out.npz")
    assert [str(d["object"]) for d in images] == ["shape-T-2"]  # only the held-out object, in its label pose
    assert int(images[0]["seed"]) == 0 and int(images[0]["tried"].sum()) == 4
    recorded = json.loads((weights / "manifest.json").read_text())
    assert recorded["metrics"]["held_out"]["images"] == 1 == json.loads(proc.stdout)["held_out"]["images"]
    assert recorded["commands"][-1] == f"gripcell collect planner --held-out --out {tmp_path / 'labels'}"
    assert recorded["files"] == manifest["files"]  # the rankers are untouched
    assert {p.name: p.read_bytes() for p in weights.glob("ranker_*.npz")} == rankers
