"""The force campaign: the networks `gripcell eval force` and `train force` need, trained once and cached.

Every network is trained under OUT/runs (so a rerun only evaluates; a training config other than the default's
under a subfolder of it named for what differs, `runs_folder`) on one gripper design's frames,
split by episode, with J-hat from that design's joint network; `Campaign` trains or reloads them and
measures them on the held-out splits. A network is reloaded only if it learned from what it would learn from now
(its episodes' checksums and its joint network, `data_fingerprint`): a data set collected again or grown trains it
again; and a force network only if it trained for the epochs the config gives its frames now (`trained_to_budget`):
a changed step budget trains it again.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, fields, replace
from pathlib import Path

import numpy as np

from perception.force import metrics
from perception.force.dataset import DatasetError, ForceDataset, sha256_file, split_of
from perception.force.nets import ForceNet, JointNet, Variant, preset
from perception.force.train import (
    Frames,
    Log,
    TrainConfig,
    force_epochs,
    joint_pixel_error,
    load_frames,
    predict_force,
    predict_joints,
    save_loss_curve,
    stderr_log,
    train_force,
    train_joints,
)
from perception.force.weights import load, save

GRIPPERS = ("origami3", "origami2")
TRAIN_SETS = {"round": ("round",), "flat": ("flat",), "round+flat": ("round", "flat"),
              "round+flat+fragile": ("round", "flat"),  # ... and the fragile suite's training episodes
              "round+flat+fragile+shapes": ("round", "flat"),  # ... and the shapes suite's (`collect --suite shapes`)
              "round+flat+shapes": ("round", "flat")}  # the test objects and the shapes suite (a design that grips no
# fragile suite: origami2)
EXTRA_SUITES = {"round+flat+fragile": ("fragile",), "round+flat+fragile+shapes": ("fragile", "shapes"),
                "round+flat+shapes": ("shapes",)}  # the other suites' training episodes each train set adds to the
# test objects'
WITH_SHAPES = ("round+flat+fragile+shapes", "round+flat+shapes")  # their joint network is trained on the same frames
# (`wide`: the test objects' and every other suite's the design has), not on the test objects alone: the keypoints of
# many shapes and heights in the fingers
JUDGED = ("test", "unseen", "fragile")  # the categories the tables judge; every other collected one is a shape
EXTRAS = ("fragile", "shapes")
SPLITS = ("train", "val", "test", "unseen") + tuple(f"{x}_{s}" for x in EXTRAS for s in ("train", "val", "test"))


@dataclass(frozen=True)
class RunSpec:
    """One trained force network of the campaign."""

    gripper: str
    variant: str
    train_on: str = "round+flat"  # key of TRAIN_SETS
    background: str | None = None  # train on one background only
    random: str = ""  # inputs replaced by noise
    preset: str = "compact"

    @property
    def key(self) -> str:
        rand = f"_rand-{self.random}" if self.random else ""
        return f"{self.gripper}_{self.preset}_{self.variant}_{self.train_on}_{self.background or 'all'}{rand}"


def data_fingerprint(parts: list[tuple[Frames, np.ndarray | None]], *extra: str) -> str:
    """What a network learns from, as a short SHA-256: the episodes (id and shard checksum) whose frames it trains and
    validates on (each part's frames, under its mask where given), and `extra` (the joint network behind its J-hat)."""
    keys = set()
    for frames, mask in parts:
        used = frames.episode if mask is None else frames.episode[mask]
        keys |= {f"{frames.episodes[i].id}:{frames.episodes[i].sha256}" for i in np.unique(used)}
    digest = hashlib.sha256("\n".join(sorted(keys) + list(extra)).encode())
    return digest.hexdigest()[:16]


def trained_to_budget(info: dict, cfg: TrainConfig) -> bool:
    """Whether a saved force network's metrics show the epochs the config gives its frames now (`force_epochs`): the
    budget's default may have changed since it was saved into OUT/runs. One saved before its history and frame count
    were kept is taken as it is."""
    done = len(info.get("history", ()))
    return done == 0 or "train_frames" not in info or done == force_epochs(info["train_frames"], cfg)


def runs_folder(out: Path, cfg: TrainConfig) -> Path:
    """Where a campaign keeps its trained networks: OUT/runs for the default training config, else the subfolder
    named for the fields that differ from it (`runs/sensor-jitter`; `--epochs 1` gives `epochs-1_min-steps-0_...`), so
    that a network trained otherwise (seed, epochs, camera jitter) never overwrites the default's or is reloaded in its
    place."""
    parts = [f.name.replace("_", "-") + ("" if value is True else f"-{value}")
             for f in fields(cfg) if (value := getattr(cfg, f.name)) != f.default]
    return out / "runs" / "_".join(parts) if parts else out / "runs"


class GripperData:
    """One gripper design's frames, split by episode, with J-hat from its joint network."""

    def __init__(self, dataset: ForceDataset, gripper: str, image_px: int, cfg: TrainConfig, log: Log) -> None:
        # The real world's episodes (`collect force --world real`) judge the shipped network in `calibrate force`; they
        # never train one: trained on, they left its real-world error where it was and the fragile bench worse (README)
        eps = dataset.select(gripper=gripper, world="clean")
        test_objects = [e for e in eps if e.meta["category"] == "test"]
        self.gripper = gripper
        log(f"{gripper}: reading {len(eps)} episodes")
        self.train = load_frames(dataset, [e for e in test_objects if split_of(e.id) == "train"], image_px, cfg.frame_stride, log)
        self.val = load_frames(dataset, [e for e in test_objects if split_of(e.id) == "val"], image_px, cfg.frame_stride, log)
        self.test = load_frames(dataset, [e for e in test_objects if split_of(e.id) == "test"], image_px, 1, log)
        self.unseen = load_frames(dataset, [e for e in eps if e.meta["category"] == "unseen"], image_px, 1, log)
        extras = {"fragile": [e for e in eps if e.meta["category"] == "fragile"],  # the fragile suite, where collected
                  "shapes": [e for e in eps if e.meta["category"] not in JUDGED]}  # the shapes suite, where collected
        for extra, episodes in extras.items():
            for split, stride in (("train", cfg.frame_stride), ("val", cfg.frame_stride), ("test", 1)):
                mine = [e for e in episodes if split_of(e.id) == split]
                none = self.train.subset(np.zeros(len(self.train), bool))
                setattr(self, f"{extra}_{split}", load_frames(dataset, mine, image_px, stride, log) if mine else none)
        self.keypoints = self.train.joints.shape[1]
        self.jhat: dict[str, np.ndarray] = {}  # J-hat of every split from the test objects' joint network ...
        self.jhat_wide: dict[str, np.ndarray] = {}  # ... and from the wide one, once it is asked for

    def parts(self, split: str, wide: bool = False) -> list[Frames]:
        """A split of the test objects, and with `wide` the fragile and shapes suites' same split (unjoined)."""
        return [getattr(self, split)] + ([getattr(self, f"{x}_{split}") for x in EXTRAS] if wide else [])

    def wide(self, split: str) -> Frames:
        """A split of the test objects with the fragile and shapes suites' same split: the wide networks' frames."""
        return Frames.concat(self.parts(split, wide=True))

    def attach_joints(self, net: JointNet, wide: bool = False) -> None:
        target = self.jhat_wide if wide else self.jhat
        for name in SPLITS:
            frames = getattr(self, name)
            target[name] = predict_joints(net, frames) if len(frames) else np.zeros((0, self.keypoints, 2), np.float32)


def episode_mask(frames: Frames, ends: tuple[str, ...], background: str | None) -> np.ndarray:
    ok = np.array([e.meta["end"] in ends and (background is None or e.meta["background"] == background)
                   for e in frames.episodes])
    return ok[frames.episode]


class Campaign:
    """Trains (or reloads) the networks and evaluates them."""

    def __init__(self, data: Path, out: Path, cfg: TrainConfig, log: Log = stderr_log) -> None:
        self.dataset = ForceDataset(data)
        self.out = out
        self.runs = runs_folder(out, cfg)
        self.cfg = cfg
        self.log = log
        self.data: dict[tuple[str, str], GripperData] = {}
        self.joint_nets: dict[tuple[str, str], JointNet] = {}
        self.joint_report: dict[tuple[str, str], dict] = {}

    def gripper(self, name: str, preset_name: str = "compact") -> GripperData:
        """A gripper's frames at a preset's resolution, with J-hat from that preset's joint network."""
        key = (name, preset_name)
        if key not in self.data:
            data = GripperData(self.dataset, name, preset(preset_name).image_px, self.cfg, self.log)
            net = self._joint_net(data, preset_name)
            data.attach_joints(net)
            self.data[key] = data
        return self.data[key]

    def wide_joints(self, gripper: str, preset_name: str = "compact") -> None:
        """Train (or reload) the wide joint network of a design and attach its J-hat to every split."""
        data = self.gripper(gripper, preset_name)
        if not data.jhat_wide:
            if not len(data.shapes_train):
                raise DatasetError(f"{self.dataset.root}: no shapes-suite episodes for {gripper} "
                                   "(collect them with: gripcell collect force --suite shapes)")
            data.attach_joints(self._joint_net(data, preset_name, wide=True), wide=True)

    def _joint_net(self, data: GripperData, preset_name: str, wide: bool = False) -> JointNet:
        key = (data.gripper, preset_name + "_wide" * wide)
        path = self.runs / f"joints_{data.gripper}_{preset_name}{'_wide' * wide}.pt"
        fingerprint = data_fingerprint([(f, None) for s in ("train", "val") for f in data.parts(s, wide)])
        cached = self._cached(path, "joints", data.gripper, fingerprint)
        if cached is not None:
            net, self.joint_report[key] = cached
        else:
            net = JointNet(preset_name, data.keypoints)
            train, val = (data.wide("train"), data.wide("val")) if wide else (data.train, data.val)
            self.log(f"training the {preset_name} joint network{' (wide)' * wide} for {data.gripper} on {len(train)} frames")
            result = train_joints(net, train, val, replace(self.cfg, epochs=self.cfg.joint_epochs), self.log,
                                  self._checkpoint(path, data.gripper))
            report = {"val_px": result["val"], "test_px": joint_pixel_error(net, data.test),
                      "unseen_px": joint_pixel_error(net, data.unseen), "train_frames": len(train),
                      "train_s": result["train_s"], "history": result["history"], "data": fingerprint}
            if len(data.fragile_test):
                report["fragile_px"] = joint_pixel_error(net, data.fragile_test)
            save(path, net, data.gripper, report)
            save_loss_curve(result["history"], ("train_loss", "val"), path.with_suffix(".png"),
                            f"{preset_name} joint network, {data.gripper} (validation: px)")
            self.joint_report[key] = report
        self.joint_nets[key] = net
        return net

    @staticmethod
    def _checkpoint(path: Path, gripper: str):  # noqa: ANN205
        """Save every epoch's weights to <run>.last.pt; the best epoch's go to <run>.pt at the end."""
        return lambda net, record: save(path.with_suffix(".last.pt"), net, gripper, {"epoch": record})

    def _cached(self, path: Path, kind: str, gripper: str, fingerprint: str) -> tuple[JointNet | ForceNet, dict] | None:
        """A network trained before on what it would learn from now (`data_fingerprint`), with its recorded metrics;
        None when there is none, or it learned from other data (the data set collected again or grown, another joint
        network): then it is trained again. A run saved before fingerprints were kept is reloaded as it is."""
        if not path.exists():
            return None
        net, info = load(path, kind, gripper)
        if info["metrics"].get("data", fingerprint) == fingerprint:
            return net, info["metrics"]
        self.log(f"{path}: trained on other data than the data set gives now; training it again")
        return None

    def force_net(self, spec: RunSpec) -> ForceNet:
        """The trained network of a run: loaded if it was trained before on the same data, else trained now."""
        path = self.runs / f"{spec.key}.pt"
        data = self.gripper(spec.gripper, spec.preset)
        ends = TRAIN_SETS[spec.train_on]
        tr = episode_mask(data.train, ends, spec.background)
        va = episode_mask(data.val, ends, spec.background)
        jhat = self._jhat(spec)
        extras = EXTRA_SUITES.get(spec.train_on, ())  # the other suites' training and validation episodes it adds
        fingerprint = data_fingerprint([(data.train, tr), (data.val, va)] + [(getattr(data, f"{x}_{s}"), None)
                                        for x in extras for s in ("train", "val")], sha256_file(self.joints_path(spec)))
        variant = Variant.parse(spec.variant, spec.random)
        cfg = self.cfg if variant.image else replace(self.cfg, epochs=self.cfg.mlp_epochs)
        cached = self._cached(path, "force", spec.gripper, fingerprint)
        if cached is not None and trained_to_budget(cached[1], cfg):
            return cached[0]
        if cached is not None:
            self.log(f"{path}: trained {len(cached[1]['history'])} epoch(s), where the budget is now "
                     f"{force_epochs(cached[1]['train_frames'], cfg)} (TrainConfig.min_steps); training it again")
        for extra in extras:
            if not len(getattr(data, f"{extra}_train")):
                raise DatasetError(f"{self.dataset.root}: no {extra}-suite episodes for {spec.gripper} "
                                   f"(collect them with: gripcell collect force --suite {extra})")
        net = ForceNet(variant, spec.preset, data.keypoints)
        train = Frames.concat([data.train.subset(tr)] + [getattr(data, f"{x}_train") for x in extras])
        val = Frames.concat([data.val.subset(va)] + [getattr(data, f"{x}_val") for x in extras])
        jtrain = np.concatenate([jhat["train"][tr]] + [jhat[f"{x}_train"] for x in extras])
        jval = np.concatenate([jhat["val"][va]] + [jhat[f"{x}_val"] for x in extras])
        self.log(f"training {spec.key} on {len(train)} frames (validation {len(val)})")
        result = train_force(net, train, jtrain, val, jval, cfg, self.log, self._checkpoint(path, spec.gripper))
        save(path, net, spec.gripper, {"val_mse": result["val"], "train_frames": len(train), "train_s": result["train_s"],
                                       "history": result["history"], "data": fingerprint})
        save_loss_curve(result["history"], ("train_loss", "val"), path.with_suffix(".png"), f"{spec.key} (MSE, N^2)")
        return net

    def run_metrics(self, spec: RunSpec) -> dict:
        """A trained run's errors on the held-out test episodes and on the unseen objects.

        Kept in <run>.eval.json with the weights' SHA-256, so a paper-preset run is evaluated once."""
        weights = self.runs / f"{spec.key}.pt"
        cache = weights.with_suffix(".eval.json")
        if cache.exists() and weights.exists():
            cached = json.loads(cache.read_text())
            if cached.get("weights_sha256") == sha256_file(weights):
                return cached["metrics"]
        pred, frames = self.predict(spec, "test")
        test = metrics.errors(frames.force, pred)
        pred, frames = self.predict(spec, "unseen")
        unseen = metrics.errors(frames.force, pred)
        out = {"test_mse": test["mse"], "test_mae": test["mae"], "unseen_mse": unseen["mse"],
               "unseen_mae": unseen["mae"], "unseen_mape": unseen["mape"]}
        if len(self.gripper(spec.gripper, spec.preset).fragile_test):
            pred, frames = self.predict(spec, "fragile_test")
            fragile = metrics.errors(frames.force, pred)
            out |= {"fragile_mse": fragile["mse"], "fragile_mae": fragile["mae"]}
        cache.write_text(json.dumps({"weights_sha256": sha256_file(weights), "metrics": out}, indent=1))
        return out

    def _jhat(self, spec: RunSpec) -> dict[str, np.ndarray]:
        """J-hat of every split from the joint network a run's force network trains on: the wide one for WITH_SHAPES."""
        data = self.gripper(spec.gripper, spec.preset)
        if spec.train_on in WITH_SHAPES:
            self.wide_joints(spec.gripper, spec.preset)
            return data.jhat_wide
        return data.jhat

    def joints_path(self, spec: RunSpec) -> Path:
        """The joint network a run's force network was trained with."""
        return self.runs / f"joints_{spec.gripper}_{spec.preset}{'_wide' * (spec.train_on in WITH_SHAPES)}.pt"

    def predict(self, spec: RunSpec, split: str, mask: np.ndarray | None = None) -> tuple[np.ndarray, Frames]:
        data = self.gripper(spec.gripper, spec.preset)
        frames, jhat = getattr(data, split), self._jhat(spec)[split]
        if mask is not None:
            frames, jhat = frames.subset(mask), jhat[mask]
        return predict_force(self.force_net(spec), frames, jhat), frames

