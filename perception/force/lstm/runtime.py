"""The image-sequence LSTM at run time, in numpy only (no torch): weight files and the rolling-window estimator.

The forward pass is torch's `nn.LSTM` (gate order i, f, g, o; c = f c + i g; h = o tanh c) from a zero state at
the window's first frame, the element-wise mean of the last LSTM's outputs over the window (or the last step's,
`Pooling.LAST`), then the FC layers
with ELUs and the linear output. Dropout is a training-time unit and is absent here. It matches the torch model
in eval mode (`perception.force.lstm.model`) to float32 rounding; tests/perception/test_lstm.py checks it.

A weight file is one .npz: every array under a fixed name and a 0-d string array `meta` that holds JSON
(format, version, the `LSTMConfig`, metrics). It is read with allow_pickle=False.
"""

from __future__ import annotations

import io
import json
from collections import deque
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from perception.force.dataset import write_bytes_atomic
from perception.force.errors import WeightsError
from perception.force.lstm.config import LSTMConfig, Pooling
from perception.force.lstm.preprocess import prepare_frame
from perception.force.origripnet import WEIGHTS_DIR  # the shipped networks' one folder

FORMAT = "gripcell-lstm-force"
VERSION = 1
__all__ = ["FORMAT", "VERSION", "WEIGHTS_DIR", "Dense", "LSTMEstimator", "LSTMLayer", "LSTMWeights", "WeightsError",
           "forward", "load_metrics", "load_weights", "shipped_path", "write_weights"]


@dataclass(frozen=True)
class LSTMLayer:
    """One LSTM layer's parameters, laid out as torch's `nn.LSTM` (gate rows i, f, g, o)."""

    weight_ih: np.ndarray  # (4 h, inputs)
    weight_hh: np.ndarray  # (4 h, h)
    bias_ih: np.ndarray  # (4 h,)
    bias_hh: np.ndarray  # (4 h,)

    @property
    def units(self) -> int:
        return self.weight_hh.shape[1]


@dataclass(frozen=True)
class Dense:
    """A fully connected layer: y = x @ weight.T + bias (torch's `nn.Linear` layout)."""

    weight: np.ndarray  # (out, in)
    bias: np.ndarray  # (out,)


@dataclass(frozen=True)
class LSTMWeights:
    """All parameters of the network: the stacked LSTMs, the FC layers (each with an ELU) and the linear output."""

    lstm: tuple[LSTMLayer, ...]  # first (fed the frames) to last
    fc: tuple[Dense, ...]  # after the mean over steps, first to last
    out: Dense  # (1, fc[-1]) to force / force_scale_n

    def arrays(self) -> dict[str, np.ndarray]:
        """The parameters by their names in a weight file."""
        named = {}
        for i, layer in enumerate(self.lstm):
            for key in ("weight_ih", "weight_hh", "bias_ih", "bias_hh"):
                named[f"lstm{i}_{key}"] = getattr(layer, key)
        for i, dense in enumerate((*self.fc, self.out)):
            name = "out" if i == len(self.fc) else f"fc{i}"
            named[f"{name}_weight"], named[f"{name}_bias"] = dense.weight, dense.bias
        return named

    @staticmethod
    def from_arrays(named: dict[str, np.ndarray], cfg: LSTMConfig) -> LSTMWeights:
        """Parameters by name (KeyError if one is missing), as float64; shapes are checked by `check_shapes`."""
        keys = ("weight_ih", "weight_hh", "bias_ih", "bias_hh")
        lstm = tuple(LSTMLayer(*(np.asarray(named[f"lstm{i}_{k}"], np.float64) for k in keys))
                     for i in range(len(cfg.hidden)))
        dense = [Dense(np.asarray(named[f"{n}_weight"], np.float64), np.asarray(named[f"{n}_bias"], np.float64))
                 for n in [f"fc{i}" for i in range(len(cfg.fc))] + ["out"]]
        return LSTMWeights(lstm, tuple(dense[:-1]), dense[-1])


def expected_shapes(cfg: LSTMConfig) -> dict[str, tuple[int, ...]]:
    """The shape of every parameter of a network of this config, by its name in a weight file."""
    shapes: dict[str, tuple[int, ...]] = {}
    width = cfg.inputs
    for i, h in enumerate(cfg.hidden):
        shapes |= {f"lstm{i}_weight_ih": (4 * h, width), f"lstm{i}_weight_hh": (4 * h, h),
                   f"lstm{i}_bias_ih": (4 * h,), f"lstm{i}_bias_hh": (4 * h,)}
        width = h
    for i, n in enumerate((*cfg.fc, 1)):
        name = "out" if i == len(cfg.fc) else f"fc{i}"
        shapes |= {f"{name}_weight": (n, width), f"{name}_bias": (n,)}
        width = n
    return shapes


def check_shapes(named: dict[str, np.ndarray], cfg: LSTMConfig) -> None:
    """ValueError naming the first parameter that is missing, of the wrong shape or not finite."""
    for name, shape in expected_shapes(cfg).items():
        if name not in named:
            raise ValueError(f"no parameter {name}")
        if tuple(named[name].shape) != shape:
            raise ValueError(f"{name} is {tuple(named[name].shape)}, the config needs {shape}")
        if not np.all(np.isfinite(named[name])):
            raise ValueError(f"{name} is not finite")


# ----- weight files -----------------------------------------------------------------------------
def shipped_path(gripper: str, weights_dir: Path | None = None) -> Path:
    """Where the `lstm` force source's network of a gripper ships (`gripcell train lstm --ship`)."""
    return Path(weights_dir or WEIGHTS_DIR) / f"lstm_{gripper}.npz"


def write_weights(path: Path, weights: LSTMWeights, cfg: LSTMConfig, metrics: dict | None = None) -> str:
    """Write the parameters with the config that rebuilds them (atomically); returns the file's SHA-256."""
    named = {k: np.asarray(v, np.float32) for k, v in weights.arrays().items()}
    check_shapes(named, cfg)
    meta = {"format": FORMAT, "version": VERSION, "config": cfg.to_dict(), "metrics": metrics or {}}
    buffer = io.BytesIO()
    np.savez_compressed(buffer, meta=np.array(json.dumps(meta, default=float)), **named)  # numpy scalars as floats
    return write_bytes_atomic(path, buffer.getvalue())


def _read_meta(path: Path) -> tuple[dict, dict[str, np.ndarray]]:
    try:
        with np.load(path, allow_pickle=False) as data:
            named = {k: data[k] for k in data.files}
        meta = json.loads(str(named.pop("meta")))
    except (OSError, ValueError, KeyError) as err:  # a damaged zip, a missing or unreadable `meta`
        raise WeightsError(f"{path}: corrupt LSTM weight file ({type(err).__name__})") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT or meta.get("version") != VERSION:
        raise WeightsError(f"{path}: not a {FORMAT} v{VERSION} weight file")
    return meta, named


def load_weights(path: Path) -> tuple[LSTMWeights, LSTMConfig]:
    """The parameters and config of a weight file; WeightsError names what is wrong (the metrics: `load_metrics`)."""
    path = Path(path)
    if not path.exists():
        raise WeightsError(f"{path}: weight file missing")
    meta, named = _read_meta(path)
    try:
        cfg = LSTMConfig.from_dict(meta["config"])
    except (KeyError, TypeError, ValueError) as err:
        raise WeightsError(f"{path}: unreadable LSTM config ({err})") from None
    try:
        check_shapes(named, cfg)
    except ValueError as err:
        raise WeightsError(f"{path}: weights do not match the network they claim ({err})") from None
    return LSTMWeights.from_arrays(named, cfg), cfg


def load_metrics(path: Path) -> dict:
    """The metrics recorded in a weight file."""
    meta, _ = _read_meta(Path(path))
    return meta.get("metrics", {})


# ----- the forward pass -------------------------------------------------------------------------
def _sigmoid(x: np.ndarray) -> np.ndarray:
    return 0.5 * (1.0 + np.tanh(0.5 * x))  # = 1 / (1 + e^-x), without overflow for large |x|


def _elu(x: np.ndarray, alpha: float) -> np.ndarray:
    return np.where(x > 0.0, x, alpha * np.expm1(np.minimum(x, 0.0)))


def lstm_layer(gates_in: np.ndarray, layer: LSTMLayer) -> np.ndarray:
    """Outputs (B, T, h) of one LSTM from a zero state, given its input projections (B, T, 4 h) = x W_ih^T + b_ih."""
    b, t, _ = gates_in.shape
    n = layer.units
    # tanh(g) = 2 sigmoid(2 g) - 1: with the g rows doubled, one sigmoid covers all four gates (numpy's per-call
    # overhead, not arithmetic, is the cost of a step at these sizes)
    double = np.where((np.arange(4 * n) // n) == 2, 2.0, 1.0)
    z_in, w_hh_t = (gates_in + layer.bias_hh) * double, layer.weight_hh.T * double
    h, c = np.zeros((b, n)), np.zeros((b, n))
    out = np.empty((b, t, n))
    for k in range(t):
        s = _sigmoid(z_in[:, k] + h @ w_hh_t)
        c = s[:, n:2 * n] * c + s[:, :n] * (2.0 * s[:, 2 * n:3 * n] - 1.0)
        h = s[:, 3 * n:] * np.tanh(c)
        out[:, k] = h
    return out


def input_projection(x: np.ndarray, layer: LSTMLayer) -> np.ndarray:
    """x (..., inputs) @ W_ih^T + b_ih: the part of an LSTM's gates that depends on one time step alone."""
    return np.asarray(x, np.float64) @ layer.weight_ih.T + layer.bias_ih


def forward(weights: LSTMWeights, cfg: LSTMConfig, windows: np.ndarray, projected: bool = False) -> np.ndarray:
    """Force estimates (B,) in N of windows (B, T, inputs) of prepared frames.

    With `projected`, the windows already hold the first LSTM's input projections (B, T, 4 h) (`input_projection`)."""
    x = windows if projected else input_projection(windows, weights.lstm[0])
    for i, layer in enumerate(weights.lstm):
        x = lstm_layer(x if i == 0 else input_projection(x, layer), layer)
    x = x.mean(axis=1) if cfg.pooling is Pooling.MEAN else x[:, -1]  # the seed's late fusion over the steps, or the last
    for dense in weights.fc:
        x = _elu(x @ dense.weight.T + dense.bias, cfg.elu_alpha)
    return (x @ weights.out.weight.T + weights.out.bias)[:, 0] * cfg.force_scale_n


# ----- the estimator ----------------------------------------------------------------------------
class LSTMEstimator:
    """Force from the last `steps` camera frames: no estimate until that many frames have been pushed.

    Push each new camera frame once (at the camera's rate, not the control loop's), so that a window spans the
    time it spanned in training.

    Each push prepares the frame and keeps its first-layer input projection (the only per-frame work that does not
    depend on the window's start); the recurrence is then rerun over the window from a zero state, as trained."""

    def __init__(self, weights: LSTMWeights, cfg: LSTMConfig) -> None:
        self.weights = weights
        self.cfg = cfg
        self._window: deque[np.ndarray] = deque(maxlen=cfg.steps)

    @staticmethod
    def load(path: Path) -> LSTMEstimator:
        """An estimator of a weight file; WeightsError names what is wrong."""
        return LSTMEstimator(*load_weights(path))

    @property
    def ready(self) -> bool:
        """Whether the window is full, so that a push gives an estimate."""
        return len(self._window) == self.cfg.steps

    def reset(self) -> None:
        """Forget the window (a new recording or a new grasp)."""
        self._window.clear()

    def push(self, rgb: np.ndarray) -> float | None:
        """Add a frame (H, W, 3) uint8; the force (N) over the last `steps` frames, None until there are that many."""
        return self.push_prepared(prepare_frame(rgb, self.cfg.preprocess))

    def push_prepared(self, features: np.ndarray) -> float | None:
        """As `push`, for a frame already prepared (`prepare_frame`): (inputs,) in [0, 1]."""
        self._window.append(input_projection(features, self.weights.lstm[0]))
        if not self.ready:
            return None
        return float(forward(self.weights, self.cfg, np.stack(self._window)[None], projected=True)[0])

    def predict(self, window: np.ndarray) -> float:
        """The force (N) of one window (steps, inputs) of prepared frames."""
        return float(self.predict_many(np.asarray(window)[None])[0])

    def predict_many(self, windows: np.ndarray) -> np.ndarray:
        """Forces (B,) in N of windows (B, steps, inputs) of prepared frames."""
        windows = np.asarray(windows)
        if windows.ndim != 3 or windows.shape[1:] != (self.cfg.steps, self.cfg.inputs):
            raise ValueError(f"windows must be (B, {self.cfg.steps}, {self.cfg.inputs}), got {windows.shape}")
        return forward(self.weights, self.cfg, windows)
