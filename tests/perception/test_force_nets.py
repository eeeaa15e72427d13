"""The force network's switches take the inputs they should and ignore the rest; training lowers the loss."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from perception.force.nets import VARIANTS, ForceNet, JointNet, Variant, soft_argmax
from perception.force.train import Frames, TrainConfig, force_inputs, train_force, train_joints
from perception.force.weights import WeightsError, load, save

K = 8


def _inputs(seed: int, n: int = 4) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    return (torch.randint(0, 255, (n, 64, 64, 3), generator=g, dtype=torch.uint8), torch.rand(n, generator=g),
            torch.rand(n, K, 2, generator=g))


@pytest.mark.parametrize("name", VARIANTS)
def test_variant_uses_exactly_its_inputs(name: str) -> None:
    torch.manual_seed(0)
    net = ForceNet(Variant.parse(name), "compact", K).eval()
    with torch.no_grad():
        net.fc[-1].bias.fill_(5.0)  # keep the output above the ReLU so every input can show
        image, pressure, joints = _inputs(0)
        base = net(image, pressure, joints)
        assert base.shape == (4,) and bool((base >= 0).all())
        other = _inputs(1)
        for slot, used in enumerate((net.variant.image, net.variant.pressure, net.variant.joints)):
            args = [image, pressure, joints]
            args[slot] = other[slot]
            changed = not torch.allclose(net(*args), base)
            assert changed == used, f"{name}: input {slot} {'ignored' if used else 'used'}"
            if not used:
                args[slot] = None  # a switched-off branch needs no input at all
                assert torch.allclose(net(*args), base)


def test_random_variants_feed_noise() -> None:
    net = ForceNet(Variant.parse("img+p+j", "p+j"), "compact", K)
    frames = Frames(np.zeros((6, 64, 64, 3), np.uint8), np.full(6, 0.5, np.float32), np.zeros((6, K, 2), np.float32),
                    np.zeros(6, np.float32), np.zeros(6, bool), np.zeros(6, int), [])
    _, p, j = force_inputs(net, frames, frames.joints, np.arange(6), np.random.default_rng(0))
    assert not torch.allclose(p, torch.full((6,), 0.5)) and float(j.abs().sum()) > 0
    with pytest.raises(ValueError):
        Variant.parse("img", "p")  # only inputs the variant takes


def test_soft_argmax_finds_the_peak() -> None:
    maps = torch.full((1, 1, 16, 16), -50.0)
    maps[0, 0, 4, 12] = 50.0
    uv = soft_argmax(maps)[0, 0]
    assert torch.allclose(uv, torch.tensor([(12 + 0.5) / 16, (4 + 0.5) / 16]), atol=1e-4)


@pytest.fixture(scope="module")
def tiny_frames() -> Frames:
    """A few real cell frames: one stepped-pressure episode per gripper design's test object."""
    from app.force.collect import EpisodeSpec, run_episode
    from perception.force.preprocess import CAMERA_PX, PRESSURE_SCALE_PA, prepare_image

    a = run_episode(EpisodeSpec("t", "origami3", "test-flat-20", "white", "steps", 1))
    return Frames(np.stack([prepare_image(im, 64) for im in a["rgb"]]), a["pressure_pa"] / PRESSURE_SCALE_PA,
                  a["keypoints_px"] / CAMERA_PX, a["force_n"], a["contact"], np.zeros(len(a["rgb"]), int), [])


@pytest.mark.slow  # about a minute here: CI's slow step runs it
def test_tiny_training_lowers_the_loss(tiny_frames: Frames) -> None:
    # 20 epochs and a seeded start: over 10 epochs from an unseeded start the last loss ran 0.33 to 0.59 of the
    # first (seeds 0 to 5 and one CI run), too close to the bound; over 20 from seeds 0 to 3, 0.18 to 0.31.
    cfg = TrainConfig(epochs=20, batch=16, min_steps=0)
    torch.manual_seed(0)
    net = ForceNet(Variant.parse("img+p+j"), "compact", K)
    result = train_force(net, tiny_frames, tiny_frames.joints, tiny_frames, tiny_frames.joints, cfg, log=lambda s: None)
    losses = [h["train_loss"] for h in result["history"]]
    assert losses[-1] < 0.5 * losses[0]
    joints = JointNet("compact", K)
    hist = train_joints(joints, tiny_frames, tiny_frames, cfg, log=lambda s: None)["history"]
    assert hist[-1]["train_loss"] < hist[0]["train_loss"]


def test_weight_files_check_what_they_hold(tmp_path: Path) -> None:
    net = ForceNet(Variant.parse("img+p"), "compact", K)
    path = tmp_path / "f.pt"
    save(path, net, "origami3", {"val_mse": 0.1})
    again, info = load(path, "force", "origami3")
    assert again.variant == net.variant and info["metrics"]["val_mse"] == 0.1
    with pytest.raises(WeightsError, match="expected joints"):
        load(path, "joints")
    with pytest.raises(WeightsError, match="not origami2"):
        load(path, "force", "origami2")
    path.write_bytes(path.read_bytes()[:1000])
    with pytest.raises(WeightsError, match="corrupt"):
        load(path, "force")
    with pytest.raises(WeightsError, match="missing"):
        load(tmp_path / "none.pt", "force")
