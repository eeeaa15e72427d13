"""OriGripNet (seed 000, Fig. 1C): a joint-position network and a force network with switches.

The force network takes any of the image (Img), the measured pressure (P) and the joint positions
that the joint network finds in the image (J): Img, Img+J, Img+P, Img+P+J (OriGripNet) and P+J
are one code path with three switches. Two presets size the CNNs:

- `paper`: the seed's ResNet18 force branch and ResNet50 joint branch (DeepLabCut's), at 112 px: at
  the camera's 128 px the pair took 25 ms a frame here, too near the seed's 26.1 ms to hold.
- `compact`: a four-stage ResNet of basic blocks (16..128 channels) for both, at 64 px.

torchvision does not import beside this torch build, so the ResNet blocks are written here.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

VARIANTS = ("img", "img+j", "img+p", "img+p+j", "p+j")


@dataclass(frozen=True)
class Variant:
    """Which inputs the force network's FC layers get, and which are replaced by noise (Table II)."""

    image: bool
    pressure: bool
    joints: bool
    random_pressure: bool = False  # feed uniform noise in place of P, in training and test
    random_joints: bool = False  # feed uniform noise in place of J

    @property
    def name(self) -> str:
        parts = [p for p, on in (("img", self.image), ("p", self.pressure), ("j", self.joints)) if on]
        base = "+".join(parts)
        rand = "+".join(p for p, on in (("p", self.random_pressure), ("j", self.random_joints)) if on)
        return f"{base}~rand:{rand}" if rand else base

    @staticmethod
    def parse(name: str, random: str = "") -> Variant:
        """`img+p+j` and the like, with `random` naming inputs to replace by noise (`p`, `j`, `p+j`)."""
        if name not in VARIANTS:
            raise ValueError(f"unknown variant {name!r} (known: {', '.join(VARIANTS)})")
        parts = set(name.split("+"))
        rand = set(random.split("+")) - {""} if random else set()
        if not rand <= {"p", "j"} or not rand <= parts:
            raise ValueError(f"--random {random!r}: only inputs the variant takes (p, j) can be replaced by noise")
        return Variant("img" in parts, "p" in parts, "j" in parts, "p" in rand, "j" in rand)


@dataclass(frozen=True)
class Preset:
    """CNN sizes and input resolution."""

    name: str
    image_px: int  # square input side (px); the wrist image is resized to it
    force_backbone: str  # "compact", "resnet18"
    joint_backbone: str  # "compact", "resnet50"


PRESETS = {
    "compact": Preset("compact", 64, "compact", "compact"),
    "paper": Preset("paper", 112, "resnet18", "resnet50"),
}


def preset(name: str) -> Preset:
    if name not in PRESETS:
        raise ValueError(f"unknown preset {name!r} (known: {', '.join(PRESETS)})")
    return PRESETS[name]


# ----- ResNet blocks ----------------------------------------------------------------------------
class BasicBlock(nn.Module):
    expansion = 1

    def __init__(self, cin: int, cout: int, stride: int) -> None:
        super().__init__()
        self.conv1 = nn.Conv2d(cin, cout, 3, stride, 1, bias=False)
        self.bn1 = nn.BatchNorm2d(cout)
        self.conv2 = nn.Conv2d(cout, cout, 3, 1, 1, bias=False)
        self.bn2 = nn.BatchNorm2d(cout)
        self.skip = _projection(cin, cout, stride)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = torch.relu(self.bn1(self.conv1(x)))
        return torch.relu(self.bn2(self.conv2(y)) + self.skip(x))


class Bottleneck(nn.Module):
    expansion = 4

    def __init__(self, cin: int, width: int, stride: int) -> None:
        super().__init__()
        cout = width * 4
        self.conv1 = nn.Conv2d(cin, width, 1, bias=False)
        self.bn1 = nn.BatchNorm2d(width)
        self.conv2 = nn.Conv2d(width, width, 3, stride, 1, bias=False)
        self.bn2 = nn.BatchNorm2d(width)
        self.conv3 = nn.Conv2d(width, cout, 1, bias=False)
        self.bn3 = nn.BatchNorm2d(cout)
        self.skip = _projection(cin, cout, stride)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = torch.relu(self.bn1(self.conv1(x)))
        y = torch.relu(self.bn2(self.conv2(y)))
        return torch.relu(self.bn3(self.conv3(y)) + self.skip(x))


def _projection(cin: int, cout: int, stride: int) -> nn.Module:
    if stride == 1 and cin == cout:
        return nn.Identity()
    return nn.Sequential(nn.Conv2d(cin, cout, 1, stride, bias=False), nn.BatchNorm2d(cout))


class ResNet(nn.Module):
    """A ResNet trunk; `forward` returns the feature maps after each stage."""

    def __init__(self, block: type[nn.Module], layers: tuple[int, ...], widths: tuple[int, ...], stem: int,
                 stem_pool: bool) -> None:
        super().__init__()
        self.stem = nn.Sequential(
            nn.Conv2d(3, stem, 7 if stem_pool else 3, 2, 3 if stem_pool else 1, bias=False), nn.BatchNorm2d(stem),
            nn.ReLU(inplace=True), *( [nn.MaxPool2d(3, 2, 1)] if stem_pool else [] ),
        )
        stages, cin = [], stem
        for i, (n, w) in enumerate(zip(layers, widths)):
            blocks = []
            for b in range(n):
                blocks.append(block(cin, w, 2 if (b == 0 and i > 0) else 1))
                cin = w * block.expansion
            stages.append(nn.Sequential(*blocks))
        self.stages = nn.ModuleList(stages)
        self.channels = [w * block.expansion for w in widths]

    def forward(self, x: torch.Tensor) -> list[torch.Tensor]:
        x = self.stem(x)
        maps = []
        for stage in self.stages:
            x = stage(x)
            maps.append(x)
        return maps


def backbone(name: str) -> ResNet:
    if name == "compact":
        return ResNet(BasicBlock, (1, 1, 1, 1), (16, 32, 64, 128), 16, stem_pool=False)
    if name == "resnet18":
        return ResNet(BasicBlock, (2, 2, 2, 2), (64, 128, 256, 512), 64, stem_pool=True)
    if name == "resnet50":
        return ResNet(Bottleneck, (3, 4, 6, 3), (64, 128, 256, 512), 64, stem_pool=True)
    raise ValueError(f"unknown backbone {name!r}")


def _normalise(image_u8: torch.Tensor) -> torch.Tensor:
    """(B, H, W, 3) uint8 -> (B, 3, H, W) float around zero."""
    return image_u8.permute(0, 3, 1, 2).float() / 127.5 - 1.0


def soft_argmax(heatmaps: torch.Tensor, spread: bool = False) -> torch.Tensor | tuple[torch.Tensor, torch.Tensor]:
    """(B, K, h, w) logits -> (B, K, 2) expected (u, v) in [0, 1] of the image; with `spread`, also
    (B, K) the heat map's standard deviation about it (fraction of the image): large when a joint is not seen."""
    b, k, h, w = heatmaps.shape
    prob = torch.softmax(heatmaps.flatten(2), dim=-1).view(b, k, h, w)
    us = (torch.arange(w, dtype=prob.dtype) + 0.5) / w
    vs = (torch.arange(h, dtype=prob.dtype) + 0.5) / h
    pu, pv = prob.sum(2), prob.sum(3)
    u, v = (pu * us).sum(-1), (pv * vs).sum(-1)
    uv = torch.stack([u, v], dim=-1)
    if not spread:
        return uv
    var = (pu * (us - u[..., None]) ** 2).sum(-1) + (pv * (vs - v[..., None]) ** 2).sum(-1)
    return uv, torch.sqrt(var)


class JointNet(nn.Module):
    """The joint layer: keypoint positions (u, v) in [0, 1] of the image from the wrist image.

    The heatmaps come at stride 4 of the input from the second stage of the compact trunk, or at
    stride 16 from ResNet50's last stage through one transposed convolution (as in DeepLabCut).
    """

    def __init__(self, preset_name: str, keypoints: int) -> None:
        super().__init__()
        self.preset = preset(preset_name)
        self.keypoints = keypoints
        self.trunk = backbone(self.preset.joint_backbone)
        if self.preset.joint_backbone == "compact":
            self.stage, c = 1, self.trunk.channels[1]
            self.head = nn.Sequential(nn.Conv2d(c, 64, 3, 1, 1), nn.ReLU(inplace=True), nn.Conv2d(64, keypoints, 1))
        else:
            # DeepLabCut's head: one transposed convolution from ResNet50's last stage to the score maps.
            self.stage, c = 3, self.trunk.channels[3]
            self.head = nn.ConvTranspose2d(c, keypoints, 4, 2, 1)

    def forward(self, image_u8: torch.Tensor) -> torch.Tensor:
        """(B, H, W, 3) uint8 at the preset's size -> (B, K, 2) in [0, 1]."""
        maps = self.trunk(_normalise(image_u8))
        return soft_argmax(self.head(maps[self.stage]))

    def with_spread(self, image_u8: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The keypoints and each one's heat-map spread (B, K) (fraction of the image)."""
        maps = self.trunk(_normalise(image_u8))
        return soft_argmax(self.head(maps[self.stage]), spread=True)


class ForceNet(nn.Module):
    """The force layer: grip force (N, >= 0) from the switched inputs.

    Inputs: image (B, H, W, 3) uint8, pressure (B,) as P / P_max, joints (B, K, 2) in [0, 1].
    A branch that is switched off is never built, so its input is ignored.
    """

    def __init__(self, variant: Variant, preset_name: str, keypoints: int) -> None:
        super().__init__()
        self.variant = variant
        self.preset = preset(preset_name)
        self.keypoints = keypoints
        width = 0
        if variant.image:
            self.trunk = backbone(self.preset.force_backbone)
            width += self.trunk.channels[-1]
        width += int(variant.pressure) + (2 * keypoints if variant.joints else 0)
        self.fc = nn.Sequential(nn.Linear(width, 256), nn.ReLU(inplace=True), nn.Linear(256, 64), nn.ReLU(inplace=True),
                                nn.Linear(64, 1))
        nn.init.constant_(self.fc[-1].bias, 0.1)  # start in the ReLU's live range

    def forward(self, image_u8: torch.Tensor | None, pressure: torch.Tensor | None,
                joints: torch.Tensor | None) -> torch.Tensor:
        parts = []
        if self.variant.image:
            parts.append(self.trunk(_normalise(image_u8))[-1].mean(dim=(2, 3)))
        if self.variant.pressure:
            parts.append(pressure.view(-1, 1).float())
        if self.variant.joints:
            parts.append(joints.flatten(1).float())
        # Grip force is a compression: the output is clamped at zero, so no contact reads exactly 0 N.
        return torch.relu(self.fc(torch.cat(parts, dim=1))).squeeze(1)
