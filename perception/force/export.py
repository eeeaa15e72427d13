"""OriGripNet's two networks as one ONNX graph, the graph the loop runs (`perception/force/origripnet.py`).

`gripcell export force` writes each shipped design's graph beside its weights and records it in the manifest
(its checksum, and the input size and validation error the runtime needs without torch); `ship` does it when it
ships new weights.
"""

from __future__ import annotations

import io
import json
import warnings
from pathlib import Path

import torch

from perception.force.dataset import sha256_file, write_bytes_atomic
from perception.force.nets import ForceNet, JointNet
from perception.force.origripnet import WEIGHTS_DIR, checked, read_manifest
from perception.force.weights import load_networks

EXPORT_COMMAND = "gripcell export force"  # what the manifest records as the graphs' maker


class OriGripNetGraph(torch.nn.Module):
    """The joint and force networks as one graph: (image, pressure) -> (force, joints), for export.

    One ONNX Runtime session over both runs faster than two, whose thread pools contend."""

    def __init__(self, joints: JointNet, force: ForceNet) -> None:
        super().__init__()
        self.joints = joints
        self.force = force

    def forward(self, image: torch.Tensor, pressure: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        jhat, spread = self.joints.with_spread(image)
        return self.force(image, pressure, jhat), jhat, spread


def export_graph(joints: JointNet, force: ForceNet, path: Path | None = None) -> bytes:
    """The ONNX graph of OriGripNet at batch 1 (written to `path` when given); returns its bytes."""
    px = force.preset.image_px
    buffer = io.BytesIO()
    with torch.no_grad(), warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the TorchScript exporter's deprecation notice
        torch.onnx.export(OriGripNetGraph(joints, force).eval(), (torch.zeros(1, px, px, 3, dtype=torch.uint8),
                          torch.zeros(1)), buffer, input_names=["image", "pressure"], output_names=["force", "joints", "spread"],
                          dynamo=False)
    if path is not None:
        write_bytes_atomic(path, buffer.getvalue())
    return buffer.getvalue()


def export_onnx(weights_dir: Path = WEIGHTS_DIR, out: Path | None = None) -> list[Path]:
    """Export every shipped design's OriGripNet to ONNX: beside the weights, recorded in their manifest (what the
    loop runs), or into `out` (recorded nowhere)."""
    manifest = read_manifest(weights_dir)
    paths = []
    for gripper, entry in sorted(manifest.get("grippers", {}).items()):
        joints, force, info = load_networks(checked(weights_dir, manifest, entry["joints"]),
                                            checked(weights_dir, manifest, entry["force"]), gripper)
        name = f"origripnet_{gripper}.onnx"
        path = (out or weights_dir) / name
        export_graph(joints, force, path)
        paths.append(path)
        if out is None:
            entry |= {"onnx": name, "image_px": force.preset.image_px, "val_mse": float(info["metrics"]["val_mse"])}
            manifest["files"][name] = sha256_file(path)
    if out is None:
        if EXPORT_COMMAND not in manifest.setdefault("commands", []):
            manifest["commands"].append(EXPORT_COMMAND)
        (weights_dir / "manifest.json").write_text(json.dumps(manifest, indent=1))
    return paths
