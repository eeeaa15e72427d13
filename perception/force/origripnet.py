"""OriGripNet as a force source: the shipped compact networks, run on each wrist frame.

The shipped weights live in perception/force/weights/ with a manifest that holds each file's
SHA-256, the commands that made them and the metrics they gave; a missing, corrupt or
mismatched file is a `WeightsError` with one line, before the loop starts.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from perception.force.nets import ForceNet, JointNet
from perception.force.sources import ContactHysteresis, ForceEstimate
from perception.force.train import PRESSURE_SCALE_PA, prepare_image
from perception.force.weights import WeightsError, load
from sim_cell.interface import Observation

WEIGHTS_DIR = Path(os.environ.get("GRIPCELL_WEIGHTS_DIR", Path(__file__).parent / "weights"))  # override for tests


def read_manifest(weights_dir: Path = WEIGHTS_DIR) -> dict:
    path = weights_dir / "manifest.json"
    if not path.exists():
        raise WeightsError(f"{path}: missing (the shipped OriGripNet weights are not installed)")
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as err:
        raise WeightsError(f"{path}: corrupt manifest ({err})") from None


def _checked(weights_dir: Path, manifest: dict, name: str) -> Path:
    path = weights_dir / name
    if not path.exists():
        raise WeightsError(f"{path}: weight file missing")
    expected = manifest.get("files", {}).get(name)
    if expected is None:
        raise WeightsError(f"{path}: not listed in {weights_dir / 'manifest.json'}")
    if hashlib.sha256(path.read_bytes()).hexdigest() != expected:
        raise WeightsError(f"{path}: does not match its manifest checksum (corrupt or replaced)")
    return path


@dataclass
class OriGripNet:
    """The joint and force networks of one gripper design, with the error they were measured at."""

    joints: JointNet
    force: ForceNet
    variance_n2: float  # validation MSE of the force network (N^2): the estimate's variance
    image_px: int

    @torch.no_grad()
    def estimate(self, rgb: np.ndarray, pressure_pa: float) -> tuple[float, np.ndarray]:
        """Force (N) and J-hat (K, 2) in [0, 1] from one 128 px wrist image and the measured pressure (Pa)."""
        image = torch.from_numpy(prepare_image(rgb, self.image_px)[None])
        jhat = self.joints(image)
        force = self.force(image, torch.tensor([pressure_pa / PRESSURE_SCALE_PA], dtype=torch.float32), jhat)
        return float(force[0]), jhat[0].numpy()


def load_shipped(gripper: str, weights_dir: Path = WEIGHTS_DIR) -> OriGripNet:
    """The shipped OriGripNet of a gripper design; WeightsError if anything is missing or off."""
    manifest = read_manifest(weights_dir)
    entry = manifest.get("grippers", {}).get(gripper)
    if entry is None:
        known = ", ".join(sorted(manifest.get("grippers", {}))) or "none"
        raise WeightsError(f"no shipped OriGripNet weights for gripper {gripper!r} (shipped: {known})")
    joints, _ = load(_checked(weights_dir, manifest, entry["joints"]), "joints", gripper)
    force, info = load(_checked(weights_dir, manifest, entry["force"]), "force", gripper)
    if not (force.variant.image and force.variant.pressure and force.variant.joints):
        raise WeightsError(f"{entry['force']}: holds {force.variant.name}, OriGripNet is img+p+j")
    if joints.keypoints != force.keypoints:
        raise WeightsError(f"{entry['joints']}: {joints.keypoints} keypoints, the force network takes {force.keypoints}")
    return OriGripNet(joints, force, float(info["metrics"]["val_mse"]), force.preset.image_px)


class OriGripNetSource:
    """Force from OriGripNet on every wrist frame; between frames the last estimate is held."""

    name = "origripnet"

    def __init__(self, gripper: str, weights_dir: Path = WEIGHTS_DIR, contact: ContactHysteresis | None = None) -> None:
        torch.set_num_threads(1)  # one frame at a time: a second thread costs more than it gives
        self.model = load_shipped(gripper, weights_dir)
        self._contact_rule = contact or ContactHysteresis()
        self._last = ForceEstimate(0.0, self.model.variance_n2, False, 0.0)
        self.last_joints: np.ndarray | None = None

    def update(self, obs: Observation) -> ForceEstimate:
        if obs.wrist is None:
            return self._last
        value, self.last_joints = self.model.estimate(obs.wrist.rgb, obs.pressure_measured_pa)
        if not np.isfinite(value):  # the pressure controller vents on a NaN estimate
            self._last = ForceEstimate(float("nan"), float("inf"), self._last.contact, obs.wrist.stamp_s)
            return self._last
        contact = self._contact_rule.next(self._last.contact, value)
        self._last = ForceEstimate(value, self.model.variance_n2, contact, obs.wrist.stamp_s, self.last_joints)
        return self._last


class _ForceGraph(torch.nn.Module):
    """ForceNet with plain tensor inputs, for export."""

    def __init__(self, net: ForceNet) -> None:
        super().__init__()
        self.net = net

    def forward(self, image: torch.Tensor, pressure: torch.Tensor, joints: torch.Tensor) -> torch.Tensor:
        return self.net(image, pressure, joints)


def export_pair(joints: JointNet, force: ForceNet, folder: Path, stem: str = "origripnet") -> tuple[Path, Path]:
    """Write the joint and force networks as ONNX graphs at batch 1; returns their paths."""
    folder.mkdir(parents=True, exist_ok=True)
    px = force.preset.image_px
    image = torch.zeros(1, px, px, 3, dtype=torch.uint8)
    jpath, fpath = folder / f"{stem}_joints.onnx", folder / f"{stem}_force.onnx"
    with torch.no_grad():
        jhat = joints(image)
        torch.onnx.export(joints, (image,), str(jpath), input_names=["image"], output_names=["joints"], dynamo=False)
        torch.onnx.export(_ForceGraph(force), (image, torch.zeros(1), jhat), str(fpath),
                          input_names=["image", "pressure", "joints"], output_names=["force"], dynamo=False)
    return jpath, fpath


def export_onnx(out: Path | None = None, weights_dir: Path = WEIGHTS_DIR) -> list[Path]:
    """Export every shipped gripper's OriGripNet to ONNX (default: beside the weights)."""
    out = out or weights_dir / "onnx"
    paths = []
    for gripper in sorted(read_manifest(weights_dir).get("grippers", {})):
        model = load_shipped(gripper, weights_dir)
        paths.extend(export_pair(model.joints, model.force, out, f"origripnet_{gripper}"))
    return paths
