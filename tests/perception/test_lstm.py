"""The image-sequence LSTM (seed 002): its preprocessing, the Table 2 network, the numpy runtime's match with
torch, the weight files, the windows of a recording and a short training run."""

from __future__ import annotations

import json
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import torch

from perception.force.errors import WeightsError
from perception.force.lstm import LSTMConfig, LSTMEstimator, LSTMPreprocess, prepare_frame, prepare_sequence, psnr_db
from perception.force.lstm.config import PRESETS, Pooling
from perception.force.lstm.metrics import mean_psnr_db
from perception.force.lstm.model import LSTMForceNet, load_net, net_from_weights, save_weights, weights_of
from perception.force.lstm.runtime import forward, load_metrics, load_weights
from perception.force.lstm.train import TrainConfig, stack_windows, train, windows

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(autouse=True, scope="module")
def _one_thread() -> Iterator[None]:
    """These networks are tiny: one torch thread is faster than two competing with the machine's other work."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


# ----- preprocessing ----------------------------------------------------------------------------
def _framed(centre: np.ndarray, rng: np.random.Generator, h: int = 200, w: int = 300) -> np.ndarray:
    """An (h, w, 3) frame of random noise (clutter) with `centre` (side = h/2, grey) at its middle."""
    frame = rng.integers(0, 256, (h, w, 3), dtype=np.uint8)
    s = centre.shape[0]
    top, left = (h - s) // 2, (w - s) // 2
    frame[top:top + s, left:left + s] = centre[..., None]
    return frame


def _split_square(side: int = 100) -> np.ndarray:
    square = np.full((side, side), 40, np.uint8)
    square[:, side // 2:] = 210
    return square


def test_crop_takes_the_centre_and_ignores_the_border() -> None:
    rng = np.random.default_rng(0)
    a, b = _framed(_split_square(), rng), _framed(_split_square(), rng)  # two different cluttered borders
    x = prepare_frame(a)
    assert x.shape == (400,) and x.dtype == np.float32
    expected = np.zeros((20, 20), np.float32)
    expected[:, 10:] = 1.0  # two grey levels: equalisation sends the dark one to 0 and the bright one to 1
    np.testing.assert_array_equal(x.reshape(20, 20), expected)
    np.testing.assert_array_equal(prepare_frame(b), x)
    raw = prepare_frame(a, LSTMPreprocess(equalise=False)).reshape(20, 20)
    np.testing.assert_allclose(raw[:, :10], 40 / 255)
    np.testing.assert_allclose(raw[:, 10:], 210 / 255)
    # a wider crop takes in the clutter
    assert not np.array_equal(prepare_frame(a, LSTMPreprocess(crop_fraction=0.9)), prepare_frame(b, LSTMPreprocess(
        crop_fraction=0.9)))


def test_equalisation_spreads_low_contrast_and_keeps_a_ramps_order() -> None:
    ramp = np.tile(np.linspace(100, 130, 100).astype(np.uint8), (100, 1))  # dim, 30 grey levels left to right
    frame = _framed(ramp, np.random.default_rng(1))
    raw = prepare_frame(frame, LSTMPreprocess(equalise=False))
    x = prepare_frame(frame).reshape(20, 20)
    assert raw.max() - raw.min() < 0.13
    assert x.min() == 0.0 and x.max() == 1.0
    assert np.all(np.diff(x, axis=1) >= 0.0) and np.all(x[:, -1] > x[:, 0])
    np.testing.assert_array_equal(x, x[:1].repeat(20, axis=0))  # each column one value, as in the ramp


def _textured(rng: np.random.Generator) -> np.ndarray:
    """A cluttered 200 x 300 frame whose centre holds a smooth bright blob on a gradient, with mild noise."""
    v, u = np.mgrid[0:100, 0:100] / 100.0
    centre = 60 + 120 * np.exp(-((u - 0.55) ** 2 + (v - 0.45) ** 2) / 0.05) + 40 * u + rng.normal(0, 3, (100, 100))
    return _framed(np.clip(centre, 0, 255).astype(np.uint8), rng)


def test_equalisation_compensates_an_exposure_change() -> None:
    frame = _textured(np.random.default_rng(2))
    darker = (frame * 0.7).astype(np.uint8)
    eq = np.abs(prepare_frame(darker) - prepare_frame(frame))
    off = LSTMPreprocess(equalise=False)
    raw = np.abs(prepare_frame(darker, off) - prepare_frame(frame, off))
    # measured here: mean 0.002 and max 0.025 equalised, against a mean of 0.12 without equalisation
    assert eq.mean() < 0.01 and eq.max() < 0.05
    assert raw.mean() > 0.1


def test_sequence_and_input_checks() -> None:
    rng = np.random.default_rng(3)
    frames = np.stack([_textured(rng) for _ in range(3)])
    seq = prepare_sequence(frames)
    assert seq.shape == (3, 400) and seq.dtype == np.float32
    np.testing.assert_array_equal(seq[1], prepare_frame(frames[1]))
    grey = frames[0, ..., 0]
    assert prepare_frame(grey).shape == (400,)
    assert prepare_frame(frames[0], LSTMPreprocess(side_px=8)).shape == (64,)
    with pytest.raises(TypeError):
        prepare_frame(frames[0].astype(np.float32))
    with pytest.raises(ValueError):
        LSTMPreprocess(crop_fraction=0.0)


# ----- the network (Table 2) --------------------------------------------------------------------
def _lstm_params(inputs: int, units: int) -> int:
    return 4 * (inputs * units + units * units + 2 * units)  # torch keeps two bias vectors per layer


def test_network_has_the_seeds_layers() -> None:
    net = LSTMForceNet(PRESETS["seed"])
    assert [(m.input_size, m.hidden_size) for m in net.lstm] == [(400, 10), (10, 5)]
    assert [(m.in_features, m.out_features) for m in net.fc] == [(5, 10), (10, 10)]
    assert (net.out.in_features, net.out.out_features) == (10, 1)
    assert net.dropout.p == pytest.approx(0.1) and net.elu.alpha == 1.0
    expected = _lstm_params(400, 10) + _lstm_params(10, 5) + (5 * 10 + 10) + (10 * 10 + 10) + (10 + 1)
    assert expected == 17001
    assert sum(p.numel() for p in net.parameters()) == expected
    assert net(torch.rand(3, 40, 400)).shape == (3,)
    single = LSTMForceNet(PRESETS["single-frame"])  # the same size, fed one frame
    assert sum(p.numel() for p in single.parameters()) == expected
    assert single(torch.rand(3, 1, 400)).shape == (3,)


def test_late_fusion_weighs_every_step() -> None:
    """The mean over steps: a change in the first frame of a window moves the estimate as well as the last."""
    torch.manual_seed(0)
    net = LSTMForceNet().eval()
    x = torch.rand(1, 40, 400)
    with torch.no_grad():
        base = net(x)
        for k in (0, 39):
            y = x.clone()
            y[0, k] = torch.rand(400)
            assert not torch.allclose(net(y), base)


def test_last_step_pooling_is_the_head_on_the_last_output() -> None:
    """`last-step`: the FC head reads the last LSTM's output at the window's last step, not the mean over steps."""
    torch.manual_seed(0)
    net = LSTMForceNet(PRESETS["last-step"]).eval()
    x = torch.rand(2, 40, 400)
    with torch.no_grad():
        h = x
        for lstm in net.lstm:
            h, _ = lstm(h)
        head = h[:, -1]
        for fc in net.fc:
            head = net.elu(fc(head))
        assert torch.allclose(net(x), net.out(head).squeeze(1))
        mean = LSTMForceNet(PRESETS["seed"]).eval()
        mean.load_state_dict(net.state_dict())
        assert not torch.allclose(mean(x), net(x))  # the same weights pooled by the mean read otherwise


def test_config_round_trips_with_its_pooling() -> None:
    for cfg in PRESETS.values():
        assert LSTMConfig.from_dict(json.loads(json.dumps(cfg.to_dict()))) == cfg
    older = PRESETS["seed"].to_dict()
    del older["pooling"]  # a weight file written before the field
    assert LSTMConfig.from_dict(older).pooling is Pooling.MEAN


# ----- the numpy runtime ------------------------------------------------------------------------
def _random_net(seed: int, cfg: LSTMConfig = PRESETS["seed"]) -> LSTMForceNet:
    torch.manual_seed(seed)
    net = LSTMForceNet(cfg)
    with torch.no_grad():
        for p in net.parameters():
            p.normal_(0.0, 0.5)  # larger than torch's init, so that every gate and both ELU branches are used
    return net.eval()


@pytest.mark.parametrize("cfg", [PRESETS["seed"], PRESETS["single-frame"], PRESETS["last-step"],
                                 LSTMConfig(steps=7, force_scale_n=3.0)])
def test_numpy_forward_equals_torch(cfg: LSTMConfig) -> None:
    net = _random_net(1, cfg)
    x = np.random.default_rng(4).random((6, cfg.steps, 400)).astype(np.float32)
    with torch.no_grad():
        expected = net(torch.from_numpy(x)).numpy().astype(np.float64) * cfg.force_scale_n
    got = forward(weights_of(net), cfg, x)
    assert np.ptp(expected) > 0.01  # the windows give different outputs, not one constant
    np.testing.assert_allclose(got, expected, atol=1e-5, rtol=0)
    np.testing.assert_allclose(net.force_n(x), expected, atol=1e-6, rtol=0)


def test_estimator_waits_for_a_full_window_then_rolls() -> None:
    net = _random_net(2)
    est = LSTMEstimator(weights_of(net), net.cfg)
    rng = np.random.default_rng(5)
    frames = rng.integers(0, 256, (45, 48, 64, 3), dtype=np.uint8)
    prepared = prepare_sequence(frames)
    out = [est.push(f) for f in frames]
    assert all(v is None for v in out[:39]) and all(isinstance(v, float) for v in out[39:])
    with torch.no_grad():
        for last in (39, 44):
            expected = float(net(torch.from_numpy(prepared[None, last - 39:last + 1]))[0])
            assert out[last] == pytest.approx(expected, abs=1e-5)
            assert est.predict(prepared[last - 39:last + 1]) == pytest.approx(expected, abs=1e-5)
    many = est.predict_many(np.stack([prepared[:40], prepared[5:]]))
    np.testing.assert_allclose(many, [out[39], out[44]], atol=1e-9)
    est.reset()
    assert not est.ready and est.push(frames[0]) is None
    with pytest.raises(ValueError):
        est.predict_many(prepared[None, :39])


def test_weights_round_trip(tmp_path: Path) -> None:
    cfg = LSTMConfig(steps=12, hidden=(8, 4), fc=(6, 6), force_scale_n=2.5, preprocess=LSTMPreprocess(0.6, 16))
    net = _random_net(3, cfg)
    path = tmp_path / "lstm.npz"
    digest = save_weights(path, net, metrics={"val_mse": 0.01})
    assert len(digest) == 64
    weights, loaded = load_weights(path)
    assert loaded == cfg and load_metrics(path) == {"val_mse": 0.01}
    x = np.random.default_rng(6).random((4, 12, 256)).astype(np.float32)
    np.testing.assert_allclose(LSTMEstimator(weights, loaded).predict_many(x), net.force_n(x), atol=1e-5)
    np.testing.assert_allclose(load_net(path).force_n(x), net.force_n(x), atol=1e-6)
    np.testing.assert_allclose(net_from_weights(weights, loaded).force_n(x), net.force_n(x), atol=1e-6)
    save_weights(tmp_path / "again.npz", weights, cfg)  # numpy parameters with their config
    assert load_weights(tmp_path / "again.npz")[1] == cfg


def test_unusable_weight_files_fail_with_their_reason(tmp_path: Path) -> None:
    net = _random_net(4)
    good = tmp_path / "good.npz"
    save_weights(good, net)
    with pytest.raises(WeightsError, match="missing"):
        load_weights(tmp_path / "none.npz")
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(WeightsError, match="corrupt"):
        load_weights(tmp_path / "junk.npz")
    with np.load(good) as data:
        named = {k: data[k] for k in data.files}
    np.savez(tmp_path / "short.npz", **(named | {"lstm1_weight_hh": np.zeros((20, 4), np.float32)}))
    with pytest.raises(WeightsError, match="lstm1_weight_hh"):
        load_weights(tmp_path / "short.npz")
    np.savez(tmp_path / "foreign.npz", **(named | {"meta": np.array('{"format": "other"}')}))
    with pytest.raises(WeightsError, match="not a gripcell-lstm-force"):
        load_weights(tmp_path / "foreign.npz")


def test_runtime_does_not_import_torch() -> None:
    code = ("import sys, perception.force.lstm, perception.force.lstm.runtime; "
            "assert 'torch' not in sys.modules, 'torch was imported'")
    done = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr


def test_psnr_is_the_seeds() -> None:
    assert psnr_db(0.0021) == pytest.approx(26.86, abs=0.1)  # Table 3, test set 1
    assert psnr_db(0.040) == pytest.approx(14.02, abs=0.1)  # Table 4, test set 1
    assert psnr_db(0.01, peak_n=2.0) == pytest.approx(10 * np.log10(400))
    assert mean_psnr_db([0.01, 0.0001]) == pytest.approx(30.0)
    assert psnr_db(0.0) == float("inf")


# ----- windows and training ---------------------------------------------------------------------
def test_windows_stay_inside_one_recording() -> None:
    feats = np.arange(12, dtype=np.float32)[:, None].repeat(3, axis=1)  # frame k holds the value k
    force = np.arange(12, dtype=np.float32) * 10
    x, y = windows(feats, force, steps=4, stride=3)
    assert x.shape == (3, 4, 3)
    np.testing.assert_array_equal(x[:, :, 0], [[0, 1, 2, 3], [3, 4, 5, 6], [6, 7, 8, 9]])
    np.testing.assert_array_equal(y, [30, 60, 90])  # the force at each window's last frame
    assert windows(feats[:3], force[:3], steps=4)[0].shape == (0, 4, 3)
    stacked = stack_windows([(feats, force), (feats[:5] + 100, force[:5])], steps=4, stride=1, force_scale_n=10.0)
    assert len(stacked) == 9 + 2
    firsts = stacked.batch(np.arange(len(stacked)))[:, :, 0].numpy()
    assert np.all(np.diff(firsts, axis=1) == 1)  # consecutive frames of one recording, never two
    np.testing.assert_array_equal(stacked.labels, np.r_[np.arange(3, 12), np.arange(3, 5)].astype(np.float32))


def _blob(d: float, rng: np.random.Generator, px: int = 80) -> np.ndarray:
    """A frame of a bright disc (radius growing with the indentation d in [0, 1]) at the centre of a textured
    surface, with fresh clutter outside the centre crop and read noise."""
    v, u = np.mgrid[0:px, 0:px] - (px - 1) / 2
    grey = 70 + 30 * np.sin(u / 3.0) + rng.normal(0, 4, (px, px))
    grey[np.hypot(u, v) < 4 + 14 * d] = 220
    frame = np.repeat(np.clip(grey, 0, 255).astype(np.uint8)[..., None], 3, axis=2)
    frame[:px // 4] = rng.integers(0, 256, (px // 4, px, 3))  # clutter above the crop
    return frame


def _recording(seed: int, frames: int = 120) -> tuple[np.ndarray, np.ndarray]:
    """Two presses: the force follows the indentation on loading and its square on unloading (hysteresis)."""
    rng = np.random.default_rng(seed)
    t = np.arange(frames) / frames * 2.0  # two cycles
    d = np.abs(np.sin(np.pi * t)) * rng.uniform(0.6, 1.0)
    loading = np.gradient(d) > 0
    force = np.where(loading, 2.0 * d, 2.0 * d**2)
    return prepare_sequence(np.stack([_blob(x, rng) for x in d])), force.astype(np.float32)


def test_training_lowers_the_loss() -> None:
    cfg = TrainConfig(model=LSTMConfig(steps=10), epochs=50, log_every=20, seed=0)
    lines: list[str] = []
    val = _recording(9)
    net, history = train([_recording(s) for s in range(3)], [val], cfg, log=lines.append)
    assert len(history.train_mse) == len(history.val_mse) == 50
    # measured: the last epoch's train MSE is 0.24 of the first's; the best validation MSE 0.56 of the variance of
    # its labels, where a constant (the training mean, all that the first epochs learn) gives 1.17
    assert history.train_mse[-1] < 0.5 * history.train_mse[0]
    features, force = val
    x, y = windows(features, force, 10)
    assert history.best_val_mse == min(history.val_mse) < 0.75 * np.var(y)
    assert np.mean((net.force_n(x) - y) ** 2) == pytest.approx(history.best_val_mse, rel=1e-4)  # the kept weights
    assert len(lines) == 4 and "epoch 50/50" in lines[-1]  # epochs 1, 20, 40 and the last
    assert not net.training


def test_the_network_starts_as_tensorflows_lstm_cell() -> None:
    """The seed's framework's initialisers (`LSTMConfig.tf_init`): torch's own saturate the gates on 400 inputs."""
    net = LSTMForceNet(PRESETS["seed"])
    first = net.lstm[0]
    h = first.hidden_size
    bias = first.bias_ih_l0.detach()
    assert torch.all(bias[h:2 * h] == 1.0) and torch.all(bias[:h] == 0.0) and torch.all(bias[2 * h:] == 0.0)
    assert torch.all(first.bias_hh_l0 == 0.0)
    assert first.weight_ih_l0.abs().max() <= np.sqrt(6.0 / (400 + 4 * h)) + 1e-7  # Glorot-uniform's bound
    w = first.weight_hh_l0.detach()  # (4h, h): orthonormal columns
    assert torch.allclose(w.T @ w, torch.eye(h), atol=1e-5)
    plain = LSTMForceNet(LSTMConfig(tf_init=False)).lstm[0]
    assert plain.bias_ih_l0.abs().max() > 0.0  # torch's uniform +-1/sqrt(h) everywhere
