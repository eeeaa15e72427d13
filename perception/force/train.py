"""Training of the joint and force networks on a force data set (seed 000, sec. II-D).

As in the seed: Adam, learning rate 1e-3 (here with a cosine decay), weight decay 1e-2 (decoupled),
MSE loss; the joint layer is trained
first and frozen, and its estimates J-hat feed the force network. Episodes are split by a hash of
their id into train (70 %), validation (10 %) and test (20 %), so no episode is in two splits.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import torch
from torch import nn

from perception.force.dataset import Episode, ForceDataset
from perception.force.nets import ForceNet, JointNet
from perception.force.preprocess import CAMERA_PX, PRESSURE_SCALE_PA, prepare_image

Log = Callable[[str], None]


def stderr_log(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


@dataclass(frozen=True)
class TrainConfig:
    """One training run's budget and optimiser (the seed's Adam settings by default)."""

    epochs: int = 12  # passes over the training frames (CNN force networks; P+J's are `mlp_epochs`) ...
    min_steps: int = 1400  # ... or more passes, where a force network's frames are few, until it has had this many
    # optimiser steps (batches), P+J's included. The networks of a subset had too few: Table III's (the flat objects
    # on black, about 1,300 frames) 252 steps from 12 epochs, their validation MSE still falling at 1.2 to 2 N^2; the
    # Round+Flat networks' 12 epochs over about 7,800 frames are 1,476. 0: exactly the epochs (`--epochs`)
    joint_epochs: int = 10  # passes for the joint network (no step budget: it always trains on every test object)
    mlp_epochs: int = 60  # passes for P+J, which has no CNN and trains in seconds
    batch: int = 64  # frames per step
    lr: float = 1e-3  # Adam learning rate
    weight_decay: float = 1e-2  # Adam weight decay
    augment: bool = True  # jitter colour and position of training images (force network)
    sensor_jitter: bool = False  # a camera's read noise and exposure on both networks' training images (off: the shipped
    # networks were trained without it, and a retraining with it, on the wide set, broke the cream puff; see README)
    frame_stride: int = 3  # keep every n-th frame of an episode (15 Hz frames are near duplicates)
    seed: int = 0


@dataclass
class Frames:
    """Frames ready for the networks, with what evaluation needs to group them."""

    image: np.ndarray  # (N, px, px, 3) uint8
    pressure: np.ndarray  # (N,) P / PRESSURE_SCALE_PA
    joints: np.ndarray  # (N, K, 2) true keypoints / CAMERA_PX
    force: np.ndarray  # (N,) true force (N)
    contact: np.ndarray  # (N,) bool
    episode: np.ndarray  # (N,) index into `episodes`
    episodes: list[Episode]

    def __len__(self) -> int:
        return len(self.force)

    @staticmethod
    def concat(parts: list[Frames]) -> Frames:
        """Frames of several sets in one (episode indices renumbered onto the joined episode list)."""
        offsets = np.cumsum([0] + [len(p.episodes) for p in parts[:-1]])
        return Frames(*(np.concatenate([getattr(p, k) for p in parts]) for k in ("image", "pressure", "joints", "force",
                                                                                 "contact")),
                      np.concatenate([p.episode + o for p, o in zip(parts, offsets)]),
                      [e for p in parts for e in p.episodes])

    def subset(self, mask: np.ndarray) -> Frames:
        idx = np.flatnonzero(mask)
        return Frames(self.image[idx], self.pressure[idx], self.joints[idx], self.force[idx], self.contact[idx],
                      self.episode[idx], self.episodes)


def load_frames(dataset: ForceDataset, episodes: list[Episode], image_px: int, stride: int = 1,
                log: Log | None = None) -> Frames:
    """Read shards one at a time from disk, keeping only the resized frames the networks eat."""
    parts: dict[str, list[np.ndarray]] = {k: [] for k in ("image", "pressure", "joints", "force", "contact", "episode")}
    start = time.perf_counter()
    for i, ep in enumerate(episodes):
        a = dataset.load(ep)
        keep = slice(None, None, stride)
        rgb = np.stack([prepare_image(im, image_px) for im in a["rgb"][keep]])
        parts["image"].append(rgb)
        parts["pressure"].append(a["pressure_pa"][keep] / PRESSURE_SCALE_PA)
        parts["joints"].append(a["keypoints_px"][keep] / CAMERA_PX)
        parts["force"].append(a["force_n"][keep])
        parts["contact"].append(a["contact"][keep])
        parts["episode"].append(np.full(len(rgb), i))
        if log and (i + 1) % 50 == 0:
            log(f"  read {i + 1}/{len(episodes)} shards ({time.perf_counter() - start:.0f} s)")
    if not episodes:
        raise ValueError("no episodes to load")
    cat = {k: np.concatenate(v) for k, v in parts.items()}
    return Frames(cat["image"], cat["pressure"].astype(np.float32), cat["joints"].astype(np.float32),
                  cat["force"].astype(np.float32), cat["contact"], cat["episode"], episodes)


def _batches(n: int, batch: int, rng: np.random.Generator | None) -> list[np.ndarray]:
    idx = rng.permutation(n) if rng is not None else np.arange(n)
    return [idx[i:i + batch] for i in range(0, n, batch)]


def _optimiser(net: nn.Module, cfg: TrainConfig) -> torch.optim.Optimizer:
    # The seed's Adam with weight decay 1e-2, decoupled (AdamW): coupled into the gradient, the same
    # decay held the joint network at 6 to 19 px of error here, against 0.8 px decoupled.
    return torch.optim.AdamW(net.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)


# ----- the shared loop ---------------------------------------------------------------------------
Checkpoint = Callable[[nn.Module, dict], None]  # called after every epoch with the net and that epoch's record


def _fit(net: nn.Module, frames: int, batch_loss: Callable[[np.ndarray, np.random.Generator], torch.Tensor],
         evaluate: Callable[[], float], cfg: TrainConfig, log: Log, label: str, checkpoint: Checkpoint | None) -> dict:
    """Adam with a cosine decay of the seed's learning rate; keeps the best validation epoch's weights."""
    torch.manual_seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    opt = _optimiser(net, cfg)
    steps = cfg.epochs * batches_per_epoch(frames, cfg)
    schedule = torch.optim.lr_scheduler.CosineAnnealingLR(opt, max(steps, 1))
    history: list[dict] = []
    best: tuple[float, dict | None] = (np.inf, None)
    start = time.perf_counter()
    for epoch in range(cfg.epochs):
        net.train()
        losses = []
        for idx in _batches(frames, cfg.batch, rng):
            loss = batch_loss(idx, rng)
            opt.zero_grad()
            loss.backward()
            opt.step()
            schedule.step()
            losses.append(loss.item())
        val = evaluate()
        history.append({"epoch": epoch + 1, "train_loss": float(np.mean(losses)), "val": val})
        log(f"{label} epoch {epoch + 1}/{cfg.epochs}: train loss {np.mean(losses):.5f}, validation {val:.4f} "
            f"({time.perf_counter() - start:.0f} s)")
        if val < best[0]:
            best = (val, {k: v.clone() for k, v in net.state_dict().items()})
        if checkpoint is not None:
            checkpoint(net, history[-1])
    net.load_state_dict(best[1])
    net.eval()
    return {"history": history, "val": best[0], "train_s": time.perf_counter() - start}


# ----- joint network ---------------------------------------------------------------------------
def train_joints(net: JointNet, train: Frames, val: Frames, cfg: TrainConfig, log: Log = stderr_log,
                 checkpoint: Checkpoint | None = None) -> dict:
    """Fit keypoints by MSE on normalised coordinates; validation is the mean pixel error."""

    def batch_loss(idx: np.ndarray, rng: np.random.Generator) -> torch.Tensor:
        images = sensor_jitter(train.image[idx], rng) if cfg.sensor_jitter else train.image[idx]
        return nn.functional.mse_loss(net(torch.from_numpy(images)), torch.from_numpy(train.joints[idx]))

    return _fit(net, len(train), batch_loss, lambda: joint_pixel_error(net, val), cfg, log, "joints", checkpoint)


@torch.no_grad()
def predict_joints(net: JointNet, frames: Frames, batch: int = 256) -> np.ndarray:
    """J-hat (N, K, 2) in [0, 1] of the image."""
    net.eval()
    out = [net(torch.from_numpy(frames.image[idx])).numpy() for idx in _batches(len(frames), batch, None)]
    return np.concatenate(out).astype(np.float32)


def joint_pixel_error(net: JointNet, frames: Frames) -> float:
    """Mean keypoint distance (px of the 128 px wrist image)."""
    pred = predict_joints(net, frames)
    return float(np.linalg.norm((pred - frames.joints) * CAMERA_PX, axis=-1).mean())


# ----- force network ---------------------------------------------------------------------------
def augment(images: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Training-time colour and position jitter of a uint8 batch (B, H, W, 3).

    A random channel order and gain per image make the object's and the table's colour useless as
    a cue, and a shift of up to 3 px keeps the image branch from reading force off exact pixel
    positions, so what it learns is the shape of the fingers and the object between them.
    """
    out = np.empty_like(images)
    for i, im in enumerate(images):
        im = im[..., rng.permutation(3)].astype(np.float32) * rng.uniform(0.75, 1.25, 3)
        dy, dx = rng.integers(-3, 4, 2)
        out[i] = np.roll(np.clip(im, 0, 255), (dy, dx), axis=(0, 1)).astype(np.uint8)
    return out


SENSOR_NOISE_MAX = 3.0  # read noise up to this standard deviation (of 255) at the networks' 64 px: 6 at 128 px
SENSOR_GAIN = 0.2  # exposure within 1 +- this


def sensor_jitter(images: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """A camera's read noise and exposure, drawn per image, on a uint8 batch (B, H, W, 3): what a real wrist camera
    adds (`sim_cell.realism.SensorConfig`). Without it the joint network's heat maps spread under 3/255 of noise
    until the monitor took the view for occluded. The colours stay: the markers are told apart by them."""
    b = len(images)
    gain = rng.uniform(1.0 - SENSOR_GAIN, 1.0 + SENSOR_GAIN, (b, 1, 1, 1)).astype(np.float32)
    sigma = rng.uniform(0.0, SENSOR_NOISE_MAX, (b, 1, 1, 1)).astype(np.float32)
    noisy = images.astype(np.float32) * gain + sigma * rng.standard_normal(images.shape, dtype=np.float32)
    return np.clip(np.rint(noisy), 0, 255).astype(np.uint8)


def force_inputs(net: ForceNet, frames: Frames, jhat: np.ndarray, idx: np.ndarray, rng: np.random.Generator,
                 train: bool = False, jitter: bool = False) -> tuple[torch.Tensor | None, torch.Tensor | None,
                                                                      torch.Tensor | None]:
    """The switched inputs of a batch; Table II's random variants get uniform noise instead.

    With `train`, the image is jittered (`augment`, then with `jitter` `sensor_jitter`) when the config asks for it."""
    v = net.variant
    image = None
    if v.image:
        image = frames.image[idx]
        if train:
            image = augment(image, rng)
            image = sensor_jitter(image, rng) if jitter else image
        image = torch.from_numpy(image)
    pressure = joints = None
    if v.pressure:
        p = rng.uniform(0, 1, len(idx)).astype(np.float32) if v.random_pressure else frames.pressure[idx]
        pressure = torch.from_numpy(p)
    if v.joints:
        j = rng.uniform(0, 1, jhat[idx].shape).astype(np.float32) if v.random_joints else jhat[idx]
        joints = torch.from_numpy(j)
    return image, pressure, joints


def batches_per_epoch(frames: int, cfg: TrainConfig) -> int:
    """Optimiser steps in one pass over this many frames (the last batch may be short)."""
    return -(-frames // cfg.batch)


def force_epochs(frames: int, cfg: TrainConfig) -> int:
    """The epochs a force network trains for on this many frames: `epochs`, or more to make `min_steps`."""
    return max(cfg.epochs, -(-cfg.min_steps // max(batches_per_epoch(frames, cfg), 1)))


def train_force(net: ForceNet, train: Frames, jhat_train: np.ndarray, val: Frames, jhat_val: np.ndarray,
                cfg: TrainConfig, log: Log = stderr_log, checkpoint: Checkpoint | None = None) -> dict:
    """Fit the force network by MSE (N^2) for `force_epochs`; validation is the MSE on the validation frames."""
    cfg = replace(cfg, epochs=force_epochs(len(train), cfg))

    def batch_loss(idx: np.ndarray, rng: np.random.Generator) -> torch.Tensor:
        pred = net(*force_inputs(net, train, jhat_train, idx, rng, train=cfg.augment, jitter=cfg.sensor_jitter))
        return nn.functional.mse_loss(pred, torch.from_numpy(train.force[idx]))

    def evaluate() -> float:
        return float(np.mean((predict_force(net, val, jhat_val) - val.force) ** 2))

    return _fit(net, len(train), batch_loss, evaluate, cfg, log, net.variant.name, checkpoint)


@torch.no_grad()
def predict_force(net: ForceNet, frames: Frames, jhat: np.ndarray, batch: int = 256, seed: int = 1) -> np.ndarray:
    """Force estimates (N,) in N."""
    net.eval()
    rng = np.random.default_rng(seed)
    out = [net(*force_inputs(net, frames, jhat, idx, rng)).numpy() for idx in _batches(len(frames), batch, None)]
    return np.concatenate(out).astype(np.float32)


def save_loss_curve(history: list[dict], keys: tuple[str, ...], path: Path, title: str) -> None:
    """A PNG of the per-epoch losses."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 3.2))
    epochs = [h["epoch"] for h in history]
    for k in keys:
        ax.plot(epochs, [h[k] for h in history], marker="o", label=k)
    ax.set_xlabel("epoch")
    ax.set_yscale("log")
    ax.set_title(title)
    ax.legend()
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
