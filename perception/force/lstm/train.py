"""Training of the image-sequence LSTM (seed 002, sec. 4.1): Adagrad, learning rate 0.1, mini-batches of 100, MSE.

A training set is a list of recordings, each one continuous (prepared frames (N, inputs), force (N,) in N). The
windows are the `steps` consecutive frames ending at each frame (every `stride`-th) of one recording, labelled with
the force at their last frame; no window spans two recordings. The validation recordings only pick the epoch whose
weights are kept (the seed uses validation for model selection alone). Never imported by the runtime.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
import torch
from torch import nn

from perception.force.lstm.config import LSTMConfig
from perception.force.lstm.model import LSTMForceNet

Log = Callable[[str], None]
Recording = tuple[np.ndarray, np.ndarray]  # one continuous recording: prepared frames (N, inputs), force (N,) in N

__all__ = ["History", "Recording", "TrainConfig", "Windows", "stack_windows", "train", "windows"]


@dataclass(frozen=True)
class TrainConfig:
    """One training run: the seed's optimiser and batch, a budget that fits a CPU, and the network it trains."""

    model: LSTMConfig = field(default_factory=LSTMConfig)  # the network (the seed's Table 2 by default)
    lr: float = 0.1  # Adagrad learning rate (the seed's)
    initial_accumulator: float = 0.1  # Adagrad's starting squared-gradient sum: TensorFlow's default, which the
    # seed's setup (TitanX, "keep prob") suggests; torch's 0 makes the first steps a full lr in every weight
    batch: int = 100  # windows per step (the seed's mini-batch)
    epochs: int = 30  # passes over the training windows: about a minute for ~6000 frames on one CPU thread (2 s an
    # epoch, measured on a busy 2-core machine); a budget, not convergence: the seed trained up to 2500 on GPUs
    stride: int = 1  # frames between the last frames of consecutive training windows
    log_every: int = 25  # epochs between progress lines
    threads: int = 1  # torch CPU threads during training (restored afterwards)
    seed: int = 0  # weight initialisation, dropout and batch order

    def __post_init__(self) -> None:
        if self.epochs < 1 or self.batch < 1 or self.stride < 1 or self.threads < 1 or self.log_every < 1:
            raise ValueError("epochs, batch, stride, threads and log_every must all be at least 1")


@dataclass(frozen=True)
class History:
    """Per-epoch errors of a run and the epoch whose weights were kept."""

    train_mse: tuple[float, ...]  # mean MSE (N^2) of each epoch's training batches (dropout on)
    val_mse: tuple[float, ...]  # MSE (N^2) over the validation windows after each epoch (eval mode)
    best_epoch: int  # 1-based epoch of the lowest validation MSE: its weights are the network returned
    train_s: float  # wall time of the run (s)

    @property
    def best_val_mse(self) -> float:
        return self.val_mse[self.best_epoch - 1]


def windows(features: np.ndarray, force: np.ndarray, steps: int, stride: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Windows (M, steps, inputs) of one continuous recording and their labels (M,): the force at each last frame.

    The m-th window ends at frame steps - 1 + m stride; a recording shorter than `steps` gives none. The windows
    are a read-only view of `features`, not a copy."""
    if len(features) != len(force):
        raise ValueError(f"{len(features)} frames but {len(force)} forces")
    if len(features) < steps:
        return np.zeros((0, steps, features.shape[1]), features.dtype), np.zeros(0, force.dtype)
    view = np.lib.stride_tricks.sliding_window_view(features, steps, axis=0)  # (N - steps + 1, inputs, steps)
    return view.transpose(0, 2, 1)[::stride], force[steps - 1::stride]


@dataclass(frozen=True)
class Windows:
    """The windows of several recordings without copying them: frames end-to-end and each window's first frame."""

    frames: np.ndarray  # (sum N, inputs) float32: the recordings' prepared frames, one after another
    starts: np.ndarray  # (M,) index into `frames` of each window's first frame; no window crosses a recording
    labels: np.ndarray  # (M,) force at each window's last frame / force_scale_n
    steps: int  # frames per window

    def __len__(self) -> int:
        return len(self.starts)

    def batch(self, idx: np.ndarray) -> torch.Tensor:
        """The windows idx as (len(idx), steps, inputs) float32."""
        return torch.from_numpy(self.frames[self.starts[idx, None] + np.arange(self.steps)])


def stack_windows(recordings: Sequence[Recording], steps: int, stride: int, force_scale_n: float) -> Windows:
    """The windows of every recording (as `windows`), labels divided by force_scale_n."""
    frames, starts, labels, offset = [], [], [], 0
    for features, force in recordings:
        if len(features) != len(force):
            raise ValueError(f"a recording has {len(features)} frames but {len(force)} forces")
        frames.append(np.asarray(features, np.float32))
        starts.append(offset + np.arange(0, max(len(features) - steps + 1, 0), stride))
        labels.append(np.asarray(force, np.float32)[steps - 1::stride] / force_scale_n)
        offset += len(features)
    if not recordings or sum(len(s) for s in starts) == 0:
        raise ValueError(f"no recording holds a window of {steps} frames")
    return Windows(np.concatenate(frames), np.concatenate(starts), np.concatenate(labels).astype(np.float32), steps)


@torch.no_grad()
def _mse(net: LSTMForceNet, data: Windows, batch: int = 500) -> float:
    """MSE (N^2) of the network in eval mode over all windows."""
    net.eval()
    total = 0.0
    for i in range(0, len(data), batch):
        idx = np.arange(i, min(i + batch, len(data)))
        err = net(data.batch(idx)) - torch.from_numpy(data.labels[idx])
        total += float((err.double() ** 2).sum())
    return total / len(data) * net.cfg.force_scale_n**2


def _epoch(net: LSTMForceNet, data: Windows, opt: torch.optim.Optimizer, batch: int, rng: np.random.Generator) -> float:
    """One pass over the training windows in shuffled mini-batches; their mean MSE (N^2)."""
    net.train()
    total = 0.0
    for idx in np.array_split(rng.permutation(len(data)), max(1, -(-len(data) // batch))):
        loss = nn.functional.mse_loss(net(data.batch(idx)), torch.from_numpy(data.labels[idx]))
        opt.zero_grad()
        loss.backward()
        opt.step()
        total += loss.item() * len(idx)
    return total / len(data) * net.cfg.force_scale_n**2


def train(train_sets: Sequence[Recording], val_sets: Sequence[Recording], cfg: TrainConfig = TrainConfig(),
          log: Log = print) -> tuple[LSTMForceNet, History]:
    """Fit a fresh network by MSE; returns it (eval mode) with the weights of its best validation epoch."""
    m = cfg.model
    data = stack_windows(train_sets, m.steps, cfg.stride, m.force_scale_n)
    val = stack_windows(val_sets, m.steps, 1, m.force_scale_n)
    threads = torch.get_num_threads()
    torch.set_num_threads(cfg.threads)
    try:
        torch.manual_seed(cfg.seed)
        rng = np.random.default_rng(cfg.seed)
        net = LSTMForceNet(m)
        opt = torch.optim.Adagrad(net.parameters(), lr=cfg.lr, initial_accumulator_value=cfg.initial_accumulator)
        start, tr, va = time.perf_counter(), [], []
        best: tuple[float, int, dict] = (np.inf, 0, {})
        for epoch in range(1, cfg.epochs + 1):
            tr.append(_epoch(net, data, opt, cfg.batch, rng))
            va.append(_mse(net, val))
            if va[-1] < best[0]:
                best = (va[-1], epoch, {k: v.clone() for k, v in net.state_dict().items()})
            if epoch % cfg.log_every == 0 or epoch in (1, cfg.epochs):
                log(f"lstm epoch {epoch}/{cfg.epochs}: train MSE {tr[-1]:.5f} N^2, validation MSE {va[-1]:.5f} N^2 "
                    f"({time.perf_counter() - start:.0f} s)")
    finally:
        torch.set_num_threads(threads)
    if not best[2]:
        raise FloatingPointError("the validation MSE was never finite: training diverged")
    net.load_state_dict(best[2])
    net.eval()
    return net, History(tuple(tr), tuple(va), best[1], time.perf_counter() - start)
