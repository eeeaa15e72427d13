"""The `lstm` force source in the one loop, on the shipped networks: a deformable object gripped on the image
sequence, recorded like every run, and the bed's press read from the images."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from app.run.inspect_rrd import read_recording
from perception.force.lstm.runtime import load_metrics, shipped_path
from tests.app.test_force_cli import gripcell


def test_the_shipped_networks_record_how_they_were_made() -> None:
    for gripper in ("origami3", "jamming"):
        metrics = load_metrics(shipped_path(gripper))
        assert metrics["gripper"] == gripper and metrics["val_mse"] > 0
        assert metrics["command"].startswith("gripcell train lstm --data data/lstm_") and "--ship" in metrics["command"]


@pytest.mark.slow  # a run of the default scenario on a soft sponge (about 20 s here)
def test_a_deformable_object_is_gripped_on_the_lstm_and_recorded(tmp_path: Path) -> None:
    rec = tmp_path / "soft.rrd"
    run = gripcell("run", "--object", "soft-sponge", "--force-source", "lstm", "--record", str(rec), "--json")
    result = json.loads(run.stdout)
    assert result["force_source"] == "lstm" and not result["broken"], run.stderr
    assert result["peak_force_true_n"] < result["force_limit_n"]
    data = read_recording(rec)
    estimates = [v[0] for _, v in data["force/estimate"] if v]  # one scalar per tick
    assert len(estimates) > 100 and max(estimates) > 0.5  # the estimate the loop ran on, as it rose in the grip
