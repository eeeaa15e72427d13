"""The loop's force estimators replayed on data-set episodes: the network, the physics estimate, and both fused.

`gripcell calibrate force` runs the shipped networks (ONNX, as the loop does) on every frame of an episode and
feeds the loop's own `ForcePipeline` with observations made from the shard: the wrist image at its pose on the
palm (the camera rides on it), the measured pressure, the command. The truth in the shard (the load cell, the
markers' pixels) only scores the result. Per frame it gives the network's raw estimate, the physics estimate from
the fitted joint angles, and the filtered estimate of each `Fusion`.

On held-out episodes of the training objects it measures the physics estimate's error model (the keypoints'
error, and the RMS error per bin of the estimate) and records it in the weights' manifest, where the `fused` and
`physics` sources read it. On the unseen objects it gives Table IV's rows for each estimator.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from perception.force.dataset import Episode, ForceDataset
from perception.force.joint_angles import JointAngleEstimator
from perception.force.observer import ForcePipeline, Fusion, MonitorConfig, ObserverConfig, PipelineConfig
from perception.force.origripnet import OriGripNet, load_shipped
from perception.force.physics import GripStatics, PhysicsNoise
from perception.force.sources import ContactHysteresis, ForceEstimate
from sim_cell.grippers import make_gripper
from sim_cell.interface import CameraFrame, GripperSpec, Observation, Pose

FUSIONS = ("origripnet", "physics", "fused")  # the force sources replayed, as the registry names them
REPLAY_CONFIG = PipelineConfig(observer=ObserverConfig(gain_sigma=0.5),
                               monitor=MonitorConfig(pressure_bias_pa=1e12, pressure_noise_pa=1e12))
# The pressure sensor's checks follow the regulator's every command; the shard keeps the command and the reading at
# 15 Hz only, against which the regulator's model reads a sound sensor as biased by 10 kPa in every fast change. The
# data's profiles step the pressure (0 to 60 kPa at once): with the gain trusted fully the prediction ran newtons off
# and gated out every measurement (filtered MAE 1.5 N against 0.42 raw)


@dataclass(frozen=True)
class Mount:
    """Where the wrist camera sits on the palm, taken once from a cell: the replay's frames are posed by it."""

    camera: Pose  # the camera's pose in the world when the palm is at `palm` (m, quaternion)
    palm: Pose
    intrinsics: np.ndarray  # (3, 3) px


def camera_mount(gripper: str) -> Mount:
    """The wrist camera's pose relative to the palm in the cell of a gripper design (fixed: it rides on the palm)."""
    from sim_cell.world import CellConfig, SimCell

    with SimCell(CellConfig(gripper=gripper)) as cell:
        obs = cell.observe(True, False, frames=True)
    return Mount(obs.wrist.pose, obs.frames["gripper/palm"], obs.wrist.intrinsics)


@dataclass(frozen=True)
class Replay:
    """Per frame of one episode (all (N,) N): the truth, the raw network, the physics estimate and each source's
    filtered estimate, with the keypoints' pixel error."""

    true_n: np.ndarray
    network_n: np.ndarray
    physics_n: np.ndarray
    physics_sigma_n: np.ndarray  # the physics estimate's own uncertainty (the fit's covariance carried, the model's)
    fused_n: np.ndarray  # the two measurements of each frame fused alone, by their variances (see `fuse_frame`)
    physics_true_n: np.ndarray  # the physics estimate from the true markers: the model alone, without the keypoints'
    # error (truth: it judges the model, it feeds nothing)
    filtered_n: dict[str, np.ndarray]  # source -> the pipeline's estimate
    contact: dict[str, np.ndarray]  # source -> the pipeline's contact flag
    keypoint_px: np.ndarray  # mean distance of the joint network's keypoints from the true markers (px)
    keypoint_err_px: np.ndarray  # (N, K): each keypoint's distance from its marker (px)
    spreads: np.ndarray  # (N, K): each keypoint's heat-map spread (fraction of the image)


class _Frames:
    """A force source that hands the pipeline the network's estimates made beforehand, frame by frame."""

    def __init__(self, name: str, estimates: list[ForceEstimate]) -> None:
        self.name = name
        self._estimates = estimates
        self.index = 0

    def update(self, obs: Observation) -> ForceEstimate:  # noqa: ARG002 - the frame is the index's
        return self._estimates[self.index]


CONTROL_HZ = 60.0  # the loop's control rate: the replay's filter runs at it, with a frame every fourth tick


def _observation(arrays: dict[str, np.ndarray], i: int, tick: int, mount: Mount) -> Observation:
    """The observation of tick `tick` after frame i as the loop would see it: the frame on tick 0 only, the pressure
    read between frames interpolated. The truth fields are nan: nothing may read them."""
    stamp = float(arrays["stamp_s"][i]) + tick / CONTROL_HZ
    later = min(i + 1, len(arrays["stamp_s"]) - 1)
    share = tick / CONTROL_HZ / max(float(arrays["stamp_s"][later] - arrays["stamp_s"][i]), 1e-9) if later > i else 0.0
    pressure = float((1.0 - share) * arrays["pressure_pa"][i] + share * arrays["pressure_pa"][later])
    wrist = CameraFrame(arrays["rgb"][i], None, stamp, mount.camera, mount.intrinsics) if tick == 0 else None
    nan = np.full((2, 3), np.nan)
    return Observation(stamp, np.zeros(7), np.zeros(7), mount.palm, nan, nan, pressure, wrist,
                       None, {"gripper/palm": mount.palm}, float("nan"), Pose((np.nan, np.nan, np.nan)))


def replay(arrays: dict[str, np.ndarray], spec: GripperSpec, net: OriGripNet, mount: Mount, frame_hz: float,
           noise: PhysicsNoise) -> Replay:
    """Every estimator of the loop over one episode's frames (see `Replay`)."""
    rule, contact, raw = ContactHysteresis(), False, []
    n = len(arrays["force_n"])
    kp_err, all_spreads = np.empty((n, arrays["keypoints_px"].shape[1])), np.empty((n, arrays["keypoints_px"].shape[1]))
    for i in range(n):
        value, jhat, spreads = net.estimate(arrays["rgb"][i], float(arrays["pressure_pa"][i]))
        contact = rule.next(contact, value)
        raw.append(net.measurement(value, jhat, spreads, contact, float(arrays["stamp_s"][i])))
        kp_err[i] = np.linalg.norm(jhat * arrays["rgb"].shape[2] - arrays["keypoints_px"][i], axis=-1)
        all_spreads[i] = spreads
    fusions = {"origripnet": Fusion(noise=noise), "physics": Fusion(False, True, noise), "fused": Fusion(True, True, noise)}
    filtered, flags, physics, sigma = {}, {}, np.empty(len(raw)), np.empty(len(raw))
    for name, fusion in fusions.items():
        source = _Frames(name, raw)
        pipe = ForcePipeline(source, spec, 1.0 / CONTROL_HZ, REPLAY_CONFIG, fusion)
        out, ticks = [], int(round(CONTROL_HZ / frame_hz))
        for i in range(len(raw)):
            source.index = i
            for tick in range(ticks):
                estimate = pipe.update(_observation(arrays, i, tick, mount), float(arrays["command_pa"][i]))
                if tick == 0:  # the estimate as the frame is fused
                    out.append(estimate)
            if name == "physics":
                physics[i], sigma[i] = pipe.physics.value_n, np.sqrt(pipe.physics.variance_n2)
        filtered[name] = np.array([e.value_n for e in out])
        flags[name] = np.array([e.contact for e in out])
    network = np.array([e.value_n for e in raw])
    fused = np.array([fuse_frame(n, e.variance_n2, p, s * s) for n, e, p, s in zip(network, raw, physics, sigma)])
    return Replay(arrays["force_n"].astype(float), network, physics, sigma, fused, _physics_of_markers(arrays, spec, mount),
                  filtered, flags, kp_err.mean(axis=1), kp_err, all_spreads)


def _physics_of_markers(arrays: dict[str, np.ndarray], spec: GripperSpec, mount: Mount) -> np.ndarray:
    """The physics estimate of each frame from the joint angles fitted to the true markers (N): the model alone."""
    fit, statics = JointAngleEstimator(spec), GripStatics(spec)
    rate = np.gradient(arrays["pressure_pa"].astype(float), arrays["stamp_s"].astype(float)) \
        if len(arrays["stamp_s"]) > 1 else np.zeros(1)
    out, q = np.empty(len(rate)), None
    for i in range(len(rate)):
        frame = CameraFrame(arrays["rgb"][i], None, float(arrays["stamp_s"][i]), mount.camera, mount.intrinsics)
        q, _ = fit.estimate(arrays["keypoints_px"][i] / arrays["rgb"].shape[2], frame, mount.palm, q)  # truth: judging
        out[i] = statics.finger_forces(q, float(arrays["pressure_pa"][i]), float(rate[i])).mean()
    return out


def fuse_frame(network_n: float, network_n2: float, physics_n: float, physics_n2: float, gate: float = 4.0) -> float:
    """One frame's two measurements (N) fused by their variances (N^2), as one Kalman update from no prior does; two
    that disagree by more than `gate` sigmas give the more certain one, a missing one the other."""
    if not np.isfinite(physics_n) or not np.isfinite(physics_n2):
        return network_n
    if abs(network_n - physics_n) > gate * np.sqrt(network_n2 + physics_n2):
        return network_n if network_n2 <= physics_n2 else physics_n
    w = physics_n2 / (network_n2 + physics_n2)
    return float(w * network_n + (1.0 - w) * physics_n)


def replay_episodes(dataset: ForceDataset, episodes: list[Episode], gripper: str, noise: PhysicsNoise,
                    log: callable = print, occlusion_spread: float | None = None,  # type: ignore[valid-type]
                    jitter_sigma_n: tuple[float, ...] | None = None) -> list[Replay]:
    """`replay` over episodes of one design, with its shipped networks; occlusion_spread: the design's measured
    clear-view level of the heat maps' spread, and jitter_sigma_n: the network's frame-to-frame error per bin (N),
    where either was measured now and is not yet (or not so) in the manifest."""
    spec, net, mount = make_gripper(gripper).spec, load_shipped(gripper), camera_mount(gripper)
    net.spread_max = occlusion_spread if occlusion_spread is not None else net.spread_max
    net.noise_jitter_sigma_n = tuple(jitter_sigma_n) if jitter_sigma_n is not None else net.noise_jitter_sigma_n
    out = []
    for k, ep in enumerate(episodes):
        out.append(replay(dataset.load(ep), spec, net, mount, dataset.frame_hz, noise))
        if (k + 1) % 20 == 0 or k + 1 == len(episodes):
            log(f"  {gripper}: {k + 1}/{len(episodes)} episodes replayed")
    return out


def concat(replays: list[Replay]) -> Replay:
    """One replay of many, frame after frame."""
    first = replays[0]
    cat = lambda get: np.concatenate([get(r) for r in replays])  # noqa: E731

    def per_keypoint(get) -> np.ndarray:  # noqa: ANN001 - designs differ in keypoints: (N, 0) across designs
        same = len({get(r).shape[1] for r in replays}) == 1
        return cat(get) if same else np.zeros((sum(len(r.true_n) for r in replays), 0))
    return replace(first, true_n=cat(lambda r: r.true_n), network_n=cat(lambda r: r.network_n),
                   fused_n=cat(lambda r: r.fused_n), physics_true_n=cat(lambda r: r.physics_true_n),
                   physics_n=cat(lambda r: r.physics_n), physics_sigma_n=cat(lambda r: r.physics_sigma_n),
                   filtered_n={k: cat(lambda r, k=k: r.filtered_n[k]) for k in first.filtered_n},
                   contact={k: cat(lambda r, k=k: r.contact[k]) for k in first.contact},
                   keypoint_px=cat(lambda r: r.keypoint_px), keypoint_err_px=per_keypoint(lambda r: r.keypoint_err_px),
                   spreads=per_keypoint(lambda r: r.spreads))
