"""The `lstm` force source: the LSTM on the wrist frames behind the registry, and the bed's press read from it."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import torch

from perception.force import FORCE_SOURCES, check_force_source, make_pipeline, source_for
from perception.force.errors import WeightsError
from perception.force.heads import WristForcePipeline
from perception.force.lstm.config import PRESETS
from perception.force.lstm.model import LSTMForceNet, save_weights
from perception.force.lstm.preprocess import prepare_sequence
from perception.force.lstm.runtime import shipped_path
from perception.force.lstm.source import LSTMSource
from perception.force.observer import PipelineConfig
from perception.force.sources import OracleForceSource
from sim_cell.grippers import make_gripper
from sim_cell.interface import Actuator, CameraFrame, HeadReading, Observation, Pose

CFG = dataclasses.replace(PRESETS["last-step"], steps=5, force_scale_n=4.0)


def _weights(tmp_path: Path, gripper: str = "origami3", val_mse: float = 0.04) -> Path:
    torch.manual_seed(0)
    net = LSTMForceNet(CFG)
    with torch.no_grad():
        for p in net.parameters():
            p.normal_(0.0, 0.5)
    path = shipped_path(gripper, tmp_path)
    save_weights(path, net.eval(), metrics={"val_mse": val_mse})
    return path


def _obs(t: float, rgb: np.ndarray | None, wrist_force_n: float = 0.0, load_cell_n: float = 0.0) -> Observation:
    frame = None if rgb is None else CameraFrame(rgb, None, t - 1 / 30, Pose((0, 0, 0)), np.eye(3))  # a period old
    return Observation(t, np.zeros(7), np.zeros(7), Pose((0, 0, 0)), np.zeros((0, 0)), np.zeros((0, 0)), 0.0, frame,
                       None, None, load_cell_n, Pose((0, 0, 0)), head=HeadReading(wrist_force_n=wrist_force_n))


def test_the_source_waits_for_its_window_then_gives_the_networks_force_held_between_frames(tmp_path: Path) -> None:
    _weights(tmp_path)
    source = LSTMSource("origami3", tmp_path)
    frames = np.random.default_rng(1).integers(0, 256, (8, 64, 64, 3), dtype=np.uint8)
    out = []
    for k, rgb in enumerate(frames):
        out.append(source.update(_obs(k / 30 + 1.0, rgb)))
    assert all(e.value_n == 0.0 and not e.contact for e in out[:4])  # no window yet: nothing seen
    prepared = prepare_sequence(frames, CFG.preprocess)
    for k in range(4, 8):
        expected = source.estimator.predict(prepared[k - 4:k + 1])
        assert out[k].value_n == pytest.approx(expected, abs=1e-9)
        assert out[k].stamp_s == pytest.approx(k / 30 + 1.0 - 1 / 30)  # the frame's time, not the tick's
        assert out[k].variance_n2 == pytest.approx(0.04)  # the validation MSE the weight file records
    assert len({round(e.value_n, 6) for e in out[4:]}) > 1  # it follows the frames
    held = source.update(_obs(2.0, None))
    assert held == out[-1]


def test_the_registry_serves_the_origami_and_the_bed_and_checks_the_weights(tmp_path: Path,
                                                                            monkeypatch: pytest.MonkeyPatch) -> None:
    entry = FORCE_SOURCES["lstm"]
    assert entry.serves == (Actuator.PRESSURE, Actuator.VACUUM)
    assert source_for("lstm", make_gripper("parallel").spec) == "jaw-effort"  # the jaws run on their own drive
    assert source_for("lstm", make_gripper("jamming").spec) == "lstm"
    monkeypatch.setattr("perception.force.lstm.runtime.WEIGHTS_DIR", tmp_path)
    with pytest.raises(WeightsError, match="missing"):
        check_force_source("lstm", "origami3")
    _weights(tmp_path, "jamming")
    check_force_source("lstm", "jamming")
    spec = make_gripper("jamming").spec
    pipe = make_pipeline("lstm", 0, spec, 1 / 60, PipelineConfig(), np.inf)
    assert isinstance(pipe, WristForcePipeline) and isinstance(pipe.press, LSTMSource) and pipe.name == "lstm"


def test_the_bed_reads_its_press_from_the_press_source_and_its_load_from_the_wrist() -> None:
    """The bed's pipeline with a press source: while fluid the push is the source's (here the load cell's, 12 N) and
    not the wrist sensor's (0 N); once jammed, the hanging load is the wrist sensor's again."""
    pipe = WristForcePipeline(press=OracleForceSource(noise_n=0.0))
    t, est = 0.0, None
    for _ in range(30):
        t += 1 / 60
        est = pipe.update(_obs(t, None, wrist_force_n=0.0, load_cell_n=12.0), 0.0)
    assert est.value_n == pytest.approx(12.0, abs=0.1) and est.contact and est.raw_n == pytest.approx(12.0)
    for _ in range(60):
        t += 1 / 60
        est = pipe.update(_obs(t, None, wrist_force_n=-1.5, load_cell_n=3.0), 1000.0)
    assert est.value_n == pytest.approx(-1.5, abs=0.1) and est.contact  # carrying: the load hangs on the wrist
    plain = WristForcePipeline()
    for _ in range(30):
        t += 1 / 60
        est = plain.update(_obs(t, None, wrist_force_n=0.0, load_cell_n=12.0), 0.0)
    assert est.value_n == pytest.approx(0.0, abs=0.05) and plain.name == "wrist-ft"  # the sensor alone: no push


def test_the_variance_is_the_held_out_error_of_the_readings_bin(tmp_path: Path) -> None:
    path = _weights(tmp_path)
    torch.manual_seed(0)
    net = LSTMForceNet(CFG)
    save_weights(path, net.eval(), metrics={"val_mse": 0.04, "noise_edges_n": [0.0, 1.0, 3.0],
                                            "noise_sigma_n": [0.05, 0.2, 0.5]})
    source = LSTMSource("origami3", tmp_path)
    assert source.variance_at(-0.1) == pytest.approx(0.05**2)  # below the first edge: the first bin's
    assert source.variance_at(0.5) == pytest.approx(0.05**2)
    assert source.variance_at(2.0) == pytest.approx(0.2**2)
    assert source.variance_at(9.0) == pytest.approx(0.5**2)  # above the last edge: the last bin's
    _weights(tmp_path)  # a file without bins: the validation MSE
    assert LSTMSource("origami3", tmp_path).variance_at(2.0) == pytest.approx(0.04)


def test_the_noise_model_never_falls_as_the_reading_rises() -> None:
    from app.lstm.grasp_data import NOISE_EDGES_N, noise_model

    torch.manual_seed(3)
    net = LSTMForceNet(CFG).eval()
    rng = np.random.default_rng(2)
    val = [(f"run{k}", rng.random((200, CFG.inputs)).astype(np.float32), rng.uniform(0.0, 6.0, 200)) for k in range(3)]
    edges, sigma = noise_model(net, val, CFG.steps)
    assert edges == list(NOISE_EDGES_N) and len(sigma) == len(edges)
    assert all(b >= a for a, b in zip(sigma, sigma[1:])) and sigma[-1] > 0
