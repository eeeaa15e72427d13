"""Weight files of the force and joint networks: what they hold and how they are checked on load."""

from __future__ import annotations

import io
from pathlib import Path

import torch
from torch import nn

from perception.force.dataset import write_bytes_atomic
from perception.force.errors import WeightsError
from perception.force.nets import ForceNet, JointNet, Variant

FORMAT = "gripcell-origripnet"
VERSION = 1
__all__ = ["FORMAT", "VERSION", "WeightsError", "load", "load_networks", "save"]


def save(path: Path, net: nn.Module, gripper: str, metrics: dict | None = None) -> str:
    """Write a network with the config that rebuilds it; returns the file's SHA-256."""
    if isinstance(net, ForceNet):
        v = net.variant
        config = {"kind": "force", "variant": [v.image, v.pressure, v.joints, v.random_pressure, v.random_joints]}
    elif isinstance(net, JointNet):
        config = {"kind": "joints"}
    else:
        raise TypeError(f"cannot save {type(net).__name__}")
    config |= {"preset": net.preset.name, "keypoints": net.keypoints, "gripper": gripper}
    payload = {"format": FORMAT, "version": VERSION, "config": config, "metrics": metrics or {},
               "state_dict": net.state_dict()}
    buffer = io.BytesIO()
    torch.save(payload, buffer)
    return write_bytes_atomic(path, buffer.getvalue())


def load(path: Path, kind: str, gripper: str | None = None) -> tuple[nn.Module, dict]:
    """Rebuild a saved network (eval mode) and its recorded metrics; WeightsError names what is wrong."""
    path = Path(path)
    if not path.exists():
        raise WeightsError(f"{path}: weight file missing")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:  # torch raises many types for a damaged file
        raise WeightsError(f"{path}: corrupt weight file ({type(err).__name__})") from None
    if not isinstance(payload, dict) or payload.get("format") != FORMAT or payload.get("version") != VERSION:
        raise WeightsError(f"{path}: not a {FORMAT} v{VERSION} weight file")
    config = payload["config"]
    if config.get("kind") != kind:
        raise WeightsError(f"{path}: holds a {config.get('kind')} network, expected {kind}")
    if gripper is not None and config.get("gripper") != gripper:
        raise WeightsError(f"{path}: trained for gripper {config.get('gripper')}, not {gripper}")
    if kind == "force":
        net: nn.Module = ForceNet(Variant(*config["variant"]), config["preset"], config["keypoints"])
    else:
        net = JointNet(config["preset"], config["keypoints"])
    try:
        net.load_state_dict(payload["state_dict"])
    except (RuntimeError, KeyError) as err:
        first = str(err).strip().splitlines()[0]
        raise WeightsError(f"{path}: weights do not match the network they claim ({first})") from None
    net.eval()
    return net, {"config": config, "metrics": payload.get("metrics", {})}


def load_networks(joints_path: Path, force_path: Path, gripper: str) -> tuple[JointNet, ForceNet, dict]:
    """The joint and force networks of a shipped OriGripNet (img+p+j, the same keypoints) and the force network's
    record; WeightsError names what is wrong."""
    joints, _ = load(joints_path, "joints", gripper)
    force, info = load(force_path, "force", gripper)
    if not (force.variant.image and force.variant.pressure and force.variant.joints):
        raise WeightsError(f"{force_path}: holds {force.variant.name}, OriGripNet is img+p+j")
    if joints.keypoints != force.keypoints:
        raise WeightsError(f"{joints_path}: {joints.keypoints} keypoints, the force network takes {force.keypoints}")
    return joints, force, info
