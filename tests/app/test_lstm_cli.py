"""The `lstm` target end to end: poke sets collected (and resumed), the seed's evaluation on them, and bad input."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from perception.force.lstm import LSTMEstimator
from perception.force.lstm.config import PRESETS
from perception.force.lstm.dataset import PokeDataset
from perception.force.lstm.runtime import load_metrics
from tests.app.test_force_cli import _one_line_exit_2, gripcell


@pytest.mark.slow  # about 3 minutes here: seven poke sets, then one trial of both networks
def test_collect_resume_and_evaluate(tmp_path: Path) -> None:
    data, out = tmp_path / "poke", tmp_path / "report"
    first = gripcell("collect", "lstm", "--out", str(data), "--sets", "7", "--materials", "sponge", "--json")
    assert first.returncode == 0, first.stderr
    assert json.loads(first.stdout)["new_sets"] == 7
    ds = PokeDataset(data)
    a = ds.load(ds.episodes[0])
    assert a["rgb"].shape[1:] == (128, 128, 3) and len(a["rgb"]) > 300  # four touches: the seed's ~470 frames a set
    assert set(np.unique(a["touch"])) == {-1, 0, 1, 2, 3} and a["force_n"].max() > 0.5
    shard = data / ds.episodes[2].file
    shard.write_bytes(shard.read_bytes()[:-40] + b"\0" * 40)  # a damaged set is collected again, the rest kept
    again = gripcell("collect", "lstm", "--out", str(data), "--sets", "7", "--materials", "sponge", "--json")
    assert again.returncode == 0 and json.loads(again.stdout)["new_sets"] == 1, again.stderr
    assert "corrupt shard" in again.stderr

    ev = gripcell("eval", "lstm", "--data", str(data), "--out", str(out), "--materials", "sponge", "--trials", "1",
                  "--epochs", "3", "--json")
    assert ev.returncode == 0, ev.stderr
    report = json.loads(ev.stdout)
    sponge = report["materials"]["sponge"]
    assert len(sponge["rows"]) == 4 and sponge["mse"] > 0
    assert sponge["psnr_db"] == pytest.approx(np.mean([10 * np.log10(1 / r["mse"]) for r in sponge["rows"]]), abs=1e-6)
    assert report["variations"] == {}  # no tube sets collected
    for name in ("lstm.md", "lstm.json", "traces.png", "hysteresis.png", "losses.png"):
        assert (out / name).stat().st_size > 0
    resumed = gripcell("eval", "lstm", "--data", str(data), "--out", str(out), "--materials", "sponge", "--trials", "1",
                       "--epochs", "3", "--json")
    assert "1 of 1 trials already" in resumed.stderr and json.loads(resumed.stdout)["materials"] == report["materials"]
    first_trial = (out / "trials" / "sponge_0.npz").read_bytes()
    more = gripcell("eval", "lstm", "--data", str(data), "--out", str(out), "--materials", "sponge", "--trials", "2",
                    "--epochs", "3", "--json")  # more trials of the same settings keep the finished one
    assert more.returncode == 0 and "1 of 2 trials already" in more.stderr, more.stderr
    assert (out / "trials" / "sponge_0.npz").read_bytes() == first_trial
    other = gripcell("eval", "lstm", "--data", str(data), "--out", str(out), "--materials", "sponge", "--trials", "1",
                     "--epochs", "4", "--json")  # other training settings start again
    assert other.returncode == 0 and "0 of 1 trials already" in other.stderr, other.stderr

    trained = gripcell("train", "lstm", "--data", str(data), "--material", "sponge", "--epochs", "2", "--preset",
                       "last-step", "--out", str(tmp_path / "weights"), "--json")
    assert trained.returncode == 0, trained.stderr
    weights = Path(json.loads(trained.stdout)["weights"])
    estimator = LSTMEstimator.load(weights)  # the loop's runtime reads what training wrote
    assert estimator.cfg == PRESETS["last-step"] and "--preset last-step" in load_metrics(weights)["command"]
    frames = ds.load(ds.episodes[0])["rgb"][:40]
    assert [estimator.push(f) is None for f in frames] == [True] * 39 + [False]


def test_bad_input_is_one_line(tmp_path: Path) -> None:
    _one_line_exit_2(gripcell("eval", "lstm", "--data", str(tmp_path / "none")), "no manifest.json")
    _one_line_exit_2(gripcell("collect", "lstm", "--out", str(tmp_path), "--materials", "jelly"), "--materials")
    _one_line_exit_2(gripcell("train", "lstm", "--data", str(tmp_path / "none")), "no manifest.json")


@pytest.mark.slow  # six more commands, two seconds each
def test_more_bad_input_is_one_line(tmp_path: Path) -> None:
    _one_line_exit_2(gripcell("train", "lstm", "--data", str(tmp_path), "--preset", "paper"), "--preset 'paper'")
    placed = PokeDataset(tmp_path / "placed", create=True)  # sets of another placement: one data set, one protocol
    placed.add("sponge_normal_00", "episodes/sponge_normal_00.npz", 400, "0" * 64, {"placement_m": 0.004})
    _one_line_exit_2(gripcell("collect", "lstm", "--out", str(tmp_path / "placed"), "--materials", "sponge"),
                     "--placement-mm 4, not 0")
    _one_line_exit_2(gripcell("collect", "lstm", "--out", str(tmp_path), "--placement-mm", "-1"), "--placement-mm")
    PokeDataset(tmp_path / "few", create=True)
    _one_line_exit_2(gripcell("eval", "lstm", "--data", str(tmp_path / "few"), "--materials", "sponge"),
                     "the protocol needs 7")


@pytest.mark.slow  # about 2 minutes here: two bed runs of the one loop, a short training, a run on its network
def test_grasp_sequences_train_the_lstm_source(tmp_path: Path) -> None:
    """`collect lstm --grasp jamming` keeps the loop's wrist frames with their labels; `train lstm` on them writes the
    weight file the `lstm` source runs, and `gripcell run --gripper jamming --force-source lstm` presses on it."""
    from perception.force.lstm.dataset import GraspSequenceDataset
    from perception.force.lstm.runtime import shipped_path

    data, weights = tmp_path / "bed", tmp_path / "weights"
    col = gripcell("collect", "lstm", "--grasp", "jamming", "--runs", "2", "--out", str(data), "--json")
    assert col.returncode == 0 and json.loads(col.stdout)["new_runs"] == 2, col.stderr
    ds = GraspSequenceDataset(data)
    a = ds.load(ds.episodes[0])
    assert a["rgb"].shape[1:] == (128, 128, 3) and np.all(np.diff(a["stamp_s"]) > 0)
    jammed = np.flatnonzero(a["command"] > 0)
    assert len(jammed) and a["command"][-1] > 0  # it ran on until the bed had jammed, then stopped
    assert a["wrist_force_n"][:jammed[0]].max() > 5.0  # the press the sensor read, the bed's label
    assert np.median(np.abs(a["wrist_force_n"][:10])) < 0.5  # ... and nothing in the air at the start (the head's
    # own inertia reads up to a newton as the arm speeds up)
    tr = gripcell("train", "lstm", "--data", str(data), "--epochs", "2", "--out", str(weights), "--json")
    assert tr.returncode == 0, tr.stderr
    metrics = json.loads(tr.stdout)
    assert metrics["gripper"] == "jamming" and metrics["val_mse"] > 0 and Path(metrics["weights"]) == \
        shipped_path("jamming", weights)
    run = gripcell("run", "pick-top", "--gripper", "jamming", "--force-source", "lstm", "--record",
                   str(tmp_path / "bed.rrd"), "--json", env={"GRIPCELL_WEIGHTS_DIR": str(weights)})
    result = json.loads(run.stdout)  # two epochs press poorly; the run's own judge says how it went
    assert result["force_source"] == "lstm" and (tmp_path / "bed.rrd").stat().st_size > 0, run.stderr


def test_grasp_collection_bad_input_is_one_line(tmp_path: Path) -> None:
    _one_line_exit_2(gripcell("collect", "lstm", "--grasp", "gripper9", "--out", str(tmp_path)), "--grasp 'gripper9'")
    _one_line_exit_2(gripcell("collect", "lstm", "--grasp", "parallel", "--out", str(tmp_path / "jaws")),
                     "not jaw")
