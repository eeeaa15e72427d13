"""OriGripNet as a force source: the shipped compact networks, run on each wrist frame.

The shipped weights live in perception/force/weights/ with a manifest that holds each file's
SHA-256, the commands that made them and the metrics they gave; a missing, corrupt or
mismatched file is a `WeightsError` with one line, before the loop starts. The loop runs the
shipped ONNX graph of the two networks (`gripcell export force` writes it from the weights and
records it) in ONNX Runtime: torch is imported only for the eager runtime (`runtime="torch"`).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from perception.force.dataset import sha256_file
from perception.force.errors import WeightsError
from perception.force.physics import PhysicsNoise
from perception.force.preprocess import PRESSURE_SCALE_PA, as_trained_exposure, prepare_image
from perception.force.sources import ContactHysteresis, ForceEstimate, Recent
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


def checked(weights_dir: Path, manifest: dict, name: str) -> Path:
    """A shipped file's path, once it exists, is listed in the manifest and matches its checksum."""
    path = weights_dir / name
    if not path.exists():
        raise WeightsError(f"{path}: weight file missing")
    expected = manifest.get("files", {}).get(name)
    if expected is None:
        raise WeightsError(f"{path}: not listed in {weights_dir / 'manifest.json'}")
    if sha256_file(path) != expected:
        raise WeightsError(f"{path}: does not match its manifest checksum (corrupt or replaced)")
    return path


def physics_noise(gripper: str, weights_dir: Path = WEIGHTS_DIR) -> PhysicsNoise:
    """The physics estimate's error model with the shipped joint network of a design, as `gripcell calibrate force`
    measured and recorded it; the defaults (1 px, 0.1 N) where it was never measured."""
    entry = read_manifest(weights_dir).get("grippers", {}).get(gripper, {}).get("physics")
    if entry is None:
        return PhysicsNoise()
    return PhysicsNoise(float(entry["keypoint_sigma_px"]), tuple(entry["noise_edges_n"]), tuple(entry["noise_sigma_n"]),
                        spread_max=tuple(entry.get("keypoint_spread_max", ())))


RUNTIMES = ("onnxruntime", "torch")  # onnxruntime first: `gripcell bench force` measured it 4x faster here


@dataclass
class OriGripNet:
    """The joint and force networks of one gripper design, with the error they were measured at."""

    variance_n2: float  # validation MSE of the force network (N^2): the estimate's variance where no noise model is
    image_px: int
    noise_edges_n: tuple[float, ...] = ()  # bins of the estimate (N) ...
    noise_sigma_n: tuple[float, ...] = ()  # ... and the RMS error measured in each on held-out steady grips (N)
    spread_max: float | None = None  # the median heat-map spread above which it sees no joints (held-out, measured)
    noise_jitter_sigma_n: tuple[float, ...] = ()  # ... the frame-to-frame part of that error per bin (N), measured on
    # held-out frames by `gripcell calibrate force`; () where never measured: the filter weighs a frame by its whole error
    session: Any = None  # the ONNX Runtime session over the shipped graph (runtime onnxruntime)
    joints: Any = None  # the eager networks, a JointNet ... (runtime torch)
    force: Any = None  # ... and a ForceNet

    def variance_at(self, force_n: float) -> float:
        """The estimate's variance (N^2) at an estimated force (N).

        Open (below the first bin's edge) it is that bin's held-out error; in contact it is the worst
        contact bin's: the estimate's error is mostly an object's bias, and a biased estimate must not
        pick itself a smaller uncertainty by reading low (measured: -0.27 N on a 0.35 N grip)."""
        if not self.noise_sigma_n:
            return self.variance_n2
        if force_n < self.noise_edges_n[1]:
            return float(self.noise_sigma_n[0]) ** 2
        return self.contact_variance_n2

    @property
    def contact_variance_n2(self) -> float:
        """The worst held-out contact bin's variance (N^2)."""
        return float(max(self.noise_sigma_n[1:])) ** 2 if self.noise_sigma_n else self.variance_n2

    def jitter_variance_at(self, force_n: float) -> float | None:
        """The frame-to-frame share of the variance (N^2) at an estimated force (N), its own bin's; None where it was
        never measured."""
        if not self.noise_jitter_sigma_n:
            return None
        b = int(np.digitize(force_n, self.noise_edges_n[1:]))
        return min(float(self.noise_jitter_sigma_n[b]) ** 2, self.variance_at(force_n))

    def measurement(self, value_n: float, jhat: np.ndarray, spreads: np.ndarray, contact: bool,
                    stamp_s: float) -> ForceEstimate:
        """One frame's estimate (N) with its noise: the variance of its bin, its frame-to-frame share, the variance
        held in contact, and the keypoints (K, 2) with their heat maps' spreads (K,)."""
        return ForceEstimate(value_n, self.variance_at(value_n), contact, stamp_s, jhat,
                             contact_variance_n2=self.contact_variance_n2, keypoint_spread=float(np.median(spreads)),
                             keypoint_spreads=spreads, keypoint_spread_max=self.spread_max,
                             jitter_variance_n2=self.jitter_variance_at(value_n))

    def estimate(self, rgb: np.ndarray, pressure_pa: float) -> tuple[float, np.ndarray, np.ndarray]:
        """Force (N), J-hat (K, 2) in [0, 1] and each keypoint's heat-map spread (K,) (fraction of the image)
        from one 128 px wrist image and the measured pressure (Pa), brought back to the trained exposure."""
        image = prepare_image(as_trained_exposure(rgb), self.image_px)[None]
        pressure = np.array([pressure_pa / PRESSURE_SCALE_PA], dtype=np.float32)
        if self.session is not None:
            force, jhat, spread = self.session.run(None, {"image": image, "pressure": pressure})
            return float(force[0]), jhat[0], spread[0]
        import torch

        with torch.no_grad():
            jhat, spread = self.joints.with_spread(torch.from_numpy(image))
            force = self.force(torch.from_numpy(image), torch.from_numpy(pressure), jhat)
        return float(force[0]), jhat[0].numpy(), spread[0].numpy()


def load_shipped(gripper: str, weights_dir: Path = WEIGHTS_DIR, runtime: str = RUNTIMES[0]) -> OriGripNet:
    """The shipped OriGripNet of a gripper design in a runtime: ONNX Runtime on the shipped graph, or the eager
    torch networks; WeightsError if anything is missing or off."""
    if runtime not in RUNTIMES:
        raise ValueError(f"unknown runtime {runtime!r} (known: {', '.join(RUNTIMES)})")
    manifest = read_manifest(weights_dir)
    entry = manifest.get("grippers", {}).get(gripper)
    if entry is None:
        known = ", ".join(sorted(manifest.get("grippers", {}))) or "none"
        raise WeightsError(f"no shipped OriGripNet weights for gripper {gripper!r} (shipped: {known})")
    noise = (tuple(entry.get("noise_edges_n", ())), tuple(entry.get("noise_sigma_n", ())),  # measured at shipping
             entry.get("physics", {}).get("occlusion_spread"),  # measured by calibrate force, as is ...
             tuple(entry.get("noise_jitter_sigma_n", ())))  # ... the error's frame-to-frame part
    if runtime == "torch":
        from perception.force.weights import load_networks

        joints, force, info = load_networks(checked(weights_dir, manifest, entry["joints"]),
                                            checked(weights_dir, manifest, entry["force"]), gripper)
        return OriGripNet(float(info["metrics"]["val_mse"]), force.preset.image_px, *noise, joints=joints, force=force)
    if "onnx" not in entry:
        raise WeightsError(f"{weights_dir / 'manifest.json'}: no ONNX graph of {gripper!r} recorded (gripcell export force)")
    graph = checked(weights_dir, manifest, entry["onnx"]).read_bytes()
    try:
        session = onnx_session(graph, threads=1)
    except Exception as err:  # onnxruntime raises its own types for a damaged graph
        raise WeightsError(f"{weights_dir / entry['onnx']}: not a usable ONNX graph ({type(err).__name__})") from None
    return OriGripNet(float(entry["val_mse"]), int(entry["image_px"]), *noise, session=session)


def onnx_session(graph: bytes, threads: int, spin: bool = False):  # noqa: ANN201 - an onnxruntime.InferenceSession
    """An ONNX Runtime session on the CPU with `threads` intra-op threads.

    Spinning threads answer faster but keep a core busy between frames: the loop turns it off so
    that physics and rendering keep their core; the latency benchmark turns it on."""
    import onnxruntime as ort

    opts = ort.SessionOptions()
    opts.intra_op_num_threads = threads
    opts.add_session_config_entry("session.intra_op.allow_spinning", "1" if spin else "0")
    return ort.InferenceSession(graph, opts, providers=["CPUExecutionProvider"])


class OriGripNetSource:
    """Force from OriGripNet on every wrist frame; between frames the last estimate is held."""

    name = "origripnet"

    def __init__(self, gripper: str, weights_dir: Path = WEIGHTS_DIR, contact: ContactHysteresis | None = None,
                 runtime: str = RUNTIMES[0], name: str = "origripnet") -> None:
        self.name = name  # the registry's name of the source it serves ("origripnet", "fused", "physics")
        self.model = load_shipped(gripper, weights_dir, runtime)
        self._contact_rule = contact or ContactHysteresis()
        self._last = ForceEstimate(0.0, self.model.variance_n2, False, 0.0)
        self.last_joints: np.ndarray | None = None
        self._recent = Recent()

    def update(self, obs: Observation) -> ForceEstimate:
        self._recent.add(obs)
        if obs.wrist is None:
            return self._last
        pressure_pa = self._recent.at_frame(obs).pressure_measured_pa  # the reading as the frame was taken
        value, self.last_joints, spreads = self.model.estimate(obs.wrist.rgb, pressure_pa)
        if not np.isfinite(value):  # the pressure controller vents on a NaN estimate
            self._last = ForceEstimate(float("nan"), float("inf"), self._last.contact, obs.wrist.stamp_s)
            return self._last
        contact = self._contact_rule.next(self._last.contact, value)
        self._last = self.model.measurement(value, self.last_joints, spreads, contact, obs.wrist.stamp_s)
        return self._last
