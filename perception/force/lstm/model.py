"""The image-sequence LSTM force network of seed 002 (Fig. 1, Table 2) in torch, for training.

    window (B, T, 400) -> LSTM 10 -> LSTM 5 -> mean over the T steps -> FC 10, ELU -> dropout -> FC 10, ELU -> linear 1

(`Pooling.LAST` takes the last step's output in place of the mean.)

The output is force / force_scale_n (`LSTMConfig`); `force_n` scales it back to N. The control loop runs the
numpy copy in `perception.force.lstm.runtime`, to which `weights_of` and `save_weights` hand the parameters.
Table 2 lists LSTM layer 1's input as 4000: a misprint for the 400 values of a 20 x 20 frame, which the text states.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from torch import nn

from perception.force.lstm.config import PRESETS, LSTMConfig, Pooling, preset
from perception.force.lstm.runtime import Dense, LSTMLayer, LSTMWeights, load_weights, write_weights

__all__ = ["PRESETS", "LSTMConfig", "LSTMForceNet", "load_net", "net_from_weights", "preset", "save_weights",
           "weights_of"]


class LSTMForceNet(nn.Module):
    """Stacked LSTMs over a window of prepared frames, their outputs' mean, and the FC head.

    forward: (B, T, cfg.inputs) float in [0, 1] -> (B,) force / cfg.force_scale_n. With cfg.steps = 1 it is the
    single-frame network of the same size (every LSTM runs one step from a zero state)."""

    def __init__(self, cfg: LSTMConfig = PRESETS["seed"]) -> None:
        super().__init__()
        self.cfg = cfg
        widths = (cfg.inputs, *cfg.hidden)
        self.lstm = nn.ModuleList(nn.LSTM(a, b, batch_first=True) for a, b in zip(widths[:-1], widths[1:]))
        widths = (cfg.hidden[-1], *cfg.fc)
        self.fc = nn.ModuleList(nn.Linear(a, b) for a, b in zip(widths[:-1], widths[1:]))
        self.elu = nn.ELU(alpha=cfg.elu_alpha)
        self.dropout = nn.Dropout(p=1.0 - cfg.keep_prob)  # between consecutive FC layers, as in Table 2
        self.out = nn.Linear(cfg.fc[-1], 1)
        if cfg.tf_init:
            self._tf_init()

    @torch.no_grad()
    def _tf_init(self) -> None:
        """TensorFlow's initialisers (`LSTMConfig.tf_init`); gate order i, f, g, o as torch stacks them."""
        for lstm in self.lstm:
            h = lstm.hidden_size
            nn.init.xavier_uniform_(lstm.weight_ih_l0)
            nn.init.orthogonal_(lstm.weight_hh_l0)
            nn.init.zeros_(lstm.bias_ih_l0)
            nn.init.zeros_(lstm.bias_hh_l0)
            lstm.bias_ih_l0[h:2 * h] = 1.0  # the forget gate's bias: remember at first
        for dense in (*self.fc, self.out):
            nn.init.xavier_uniform_(dense.weight)
            nn.init.zeros_(dense.bias)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        for lstm in self.lstm:
            x, _ = lstm(x)
        x = x.mean(dim=1) if self.cfg.pooling is Pooling.MEAN else x[:, -1]  # the seed's late fusion, or the last step
        for i, fc in enumerate(self.fc):
            x = self.elu(fc(self.dropout(x) if i > 0 else x))
        return self.out(x).squeeze(1)

    @torch.no_grad()
    def force_n(self, windows: np.ndarray, batch: int = 512) -> np.ndarray:
        """Force estimates (B,) in N of windows (B, T, inputs), in eval mode."""
        self.eval()
        out = [self(torch.from_numpy(np.array(windows[i:i + batch], np.float32))).numpy()
               for i in range(0, len(windows), batch)]
        return np.concatenate(out).astype(np.float64) * self.cfg.force_scale_n if out else np.zeros(0)


def _array(t: torch.Tensor) -> np.ndarray:
    return t.detach().cpu().numpy().astype(np.float64)


def weights_of(net: LSTMForceNet) -> LSTMWeights:
    """The network's parameters as numpy arrays for the runtime."""
    lstm = tuple(LSTMLayer(_array(m.weight_ih_l0), _array(m.weight_hh_l0), _array(m.bias_ih_l0), _array(m.bias_hh_l0))
                 for m in net.lstm)
    fc = tuple(Dense(_array(m.weight), _array(m.bias)) for m in net.fc)
    return LSTMWeights(lstm, fc, Dense(_array(net.out.weight), _array(net.out.bias)))


def net_from_weights(weights: LSTMWeights, cfg: LSTMConfig) -> LSTMForceNet:
    """A torch network (eval mode) holding the given parameters."""
    net = LSTMForceNet(cfg)
    state = {}
    for i, layer in enumerate(weights.lstm):
        for key in ("weight_ih", "weight_hh", "bias_ih", "bias_hh"):
            state[f"lstm.{i}.{key}_l0"] = torch.from_numpy(np.asarray(getattr(layer, key), np.float32))
    for i, dense in enumerate(weights.fc):
        state[f"fc.{i}.weight"], state[f"fc.{i}.bias"] = (torch.from_numpy(np.asarray(a, np.float32))
                                                          for a in (dense.weight, dense.bias))
    state["out.weight"], state["out.bias"] = (torch.from_numpy(np.asarray(a, np.float32))
                                              for a in (weights.out.weight, weights.out.bias))
    net.load_state_dict(state)
    return net.eval()


def save_weights(path: Path, net_or_arrays: LSTMForceNet | LSTMWeights, cfg: LSTMConfig | None = None,
                 metrics: dict | None = None) -> str:
    """Write a network (or its numpy parameters with their config) as a runtime weight file; returns its SHA-256."""
    if isinstance(net_or_arrays, LSTMForceNet):
        if cfg is not None and cfg != net_or_arrays.cfg:
            raise ValueError("cfg differs from the network's own config")
        cfg, weights = net_or_arrays.cfg, weights_of(net_or_arrays)
    elif cfg is None:
        raise ValueError("numpy parameters need their LSTMConfig")
    else:
        weights = net_or_arrays
    return write_weights(path, weights, cfg, metrics)


def load_net(path: Path) -> LSTMForceNet:
    """A torch network (eval mode) from a runtime weight file (to evaluate or fine-tune); WeightsError if unusable."""
    return net_from_weights(*load_weights(path))
