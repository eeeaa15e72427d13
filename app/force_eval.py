"""`gripcell eval force`: seed 000's Tables I to IV and Figs. 3 and 4, replicated on cell data.

The campaign trains every network the tables need (cached under OUT/runs, so a rerun only
evaluates), then writes OUT/report.md, OUT/report.json and the plots beside them.

- Table I: each variant trained on Round, Flat and Round+Flat test objects of one gripper design,
  tested on the held-out episodes of both ends; MSE and compute time per frame.
- Table II: random values fed in place of P, J or both (origami3, Round+Flat).
- Table III: contact recall on gripping and on releasing, trained and tested on flat objects on
  the black background, with the false-contact rate.
- Table IV: the unseen cylinder, sphere and cup (never in training): MSE, MAE and MAPE.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import torch

from app.force_bench import median_ms
from perception.force import metrics
from perception.force.dataset import DatasetError, ForceDataset, sha256_file
from perception.force.nets import PRESETS, VARIANTS, ForceNet, JointNet, Variant, preset
from perception.force.train import (
    Frames,
    Log,
    TrainConfig,
    joint_pixel_error,
    load_frames,
    predict_force,
    predict_joints,
    save_loss_curve,
    split_of,
    stderr_log,
    train_force,
    train_joints,
)
from perception.force.weights import load, save

GRIPPERS = ("origami3", "origami2")
TRAIN_SETS = {"round": ("round",), "flat": ("flat",), "round+flat": ("round", "flat"),
              "round+flat+fragile": ("round", "flat")}  # ... and the fragile suite's training episodes
WITH_FRAGILE = ("round+flat+fragile",)
TABLE1_TRAIN_SETS = ("round", "flat", "round+flat")  # the seed's Table I columns
SPLITS = ("train", "val", "test", "unseen", "fragile_train", "fragile_val", "fragile_test")
TABLE2 = (("img", ""), ("img+p", "p"), ("img+p+j", "p+j"), ("img+p+j", "p"), ("img+p+j", "j"), ("img+p+j", ""))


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


class GripperData:
    """One gripper design's frames, split by episode, with J-hat from its joint network."""

    def __init__(self, dataset: ForceDataset, gripper: str, image_px: int, cfg: TrainConfig, log: Log) -> None:
        eps = dataset.select(gripper=gripper)
        test_objects = [e for e in eps if e.meta["category"] == "test"]
        self.gripper = gripper
        log(f"{gripper}: reading {len(eps)} episodes")
        self.train = load_frames(dataset, [e for e in test_objects if split_of(e.id) == "train"], image_px, cfg.frame_stride, log)
        self.val = load_frames(dataset, [e for e in test_objects if split_of(e.id) == "val"], image_px, cfg.frame_stride, log)
        self.test = load_frames(dataset, [e for e in test_objects if split_of(e.id) == "test"], image_px, 1, log)
        self.unseen = load_frames(dataset, [e for e in eps if e.meta["category"] == "unseen"], image_px, 1, log)
        fragile = [e for e in eps if e.meta["category"] == "fragile"]  # the fragile suite, where collected
        for split, stride in (("train", cfg.frame_stride), ("val", cfg.frame_stride), ("test", 1)):
            mine = [e for e in fragile if split_of(e.id) == split]
            none = self.train.subset(np.zeros(len(self.train), bool))
            setattr(self, f"fragile_{split}", load_frames(dataset, mine, image_px, stride, log) if mine else none)
        self.keypoints = self.train.joints.shape[1]
        self.jhat: dict[str, np.ndarray] = {}

    def attach_joints(self, net: JointNet) -> None:
        for name in SPLITS:
            frames = getattr(self, name)
            self.jhat[name] = predict_joints(net, frames) if len(frames) else np.zeros((0, self.keypoints, 2), np.float32)


def _mask(frames: Frames, ends: tuple[str, ...], background: str | None) -> np.ndarray:
    ok = np.array([e.meta["end"] in ends and (background is None or e.meta["background"] == background)
                   for e in frames.episodes])
    return ok[frames.episode]


class Campaign:
    """Trains (or reloads) the networks and evaluates them."""

    def __init__(self, data: Path, out: Path, cfg: TrainConfig, log: Log = stderr_log) -> None:
        self.dataset = ForceDataset(data)
        self.out = out
        self.runs = out / "runs"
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

    def _joint_net(self, data: GripperData, preset_name: str) -> JointNet:
        key = (data.gripper, preset_name)
        path = self.runs / f"joints_{data.gripper}_{preset_name}.pt"
        if path.exists():
            net, info = load(path, "joints", data.gripper)
            self.joint_report[key] = info["metrics"]
        else:
            net = JointNet(preset_name, data.keypoints)
            self.log(f"training the {preset_name} joint network for {data.gripper} on {len(data.train)} frames")
            result = train_joints(net, data.train, data.val, replace(self.cfg, epochs=self.cfg.joint_epochs), self.log,
                                  self._checkpoint(path, data.gripper))
            report = {"val_px": result["val"], "test_px": joint_pixel_error(net, data.test),
                      "unseen_px": joint_pixel_error(net, data.unseen), "train_frames": len(data.train),
                      "train_s": result["train_s"], "history": result["history"]}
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

    def force_net(self, spec: RunSpec) -> ForceNet:
        """The trained network of a run: loaded if it was trained before, else trained now."""
        path = self.runs / f"{spec.key}.pt"
        data = self.gripper(spec.gripper, spec.preset)
        if path.exists():
            return load(path, "force", spec.gripper)[0]
        variant = Variant.parse(spec.variant, spec.random)
        net = ForceNet(variant, spec.preset, data.keypoints)
        ends = TRAIN_SETS[spec.train_on]
        tr = _mask(data.train, ends, spec.background)
        va = _mask(data.val, ends, spec.background)
        train, val = data.train.subset(tr), data.val.subset(va)
        jtrain, jval = data.jhat["train"][tr], data.jhat["val"][va]
        if spec.train_on in WITH_FRAGILE:
            if not len(data.fragile_train):
                raise DatasetError(f"{self.dataset.root}: no fragile-suite episodes for {spec.gripper} "
                                   "(collect them with: gripcell collect force --suite fragile)")
            train, val = Frames.concat([train, data.fragile_train]), Frames.concat([val, data.fragile_val])
            jtrain = np.concatenate([jtrain, data.jhat["fragile_train"]])
            jval = np.concatenate([jval, data.jhat["fragile_val"]])
        self.log(f"training {spec.key} on {len(train)} frames (validation {len(val)})")
        cfg = self.cfg if variant.image else replace(self.cfg, epochs=self.cfg.mlp_epochs)
        result = train_force(net, train, jtrain, val, jval, cfg, self.log, self._checkpoint(path, spec.gripper))
        save(path, net, spec.gripper, {"val_mse": result["val"], "train_frames": len(train), "train_s": result["train_s"],
                                       "history": result["history"]})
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

    def predict(self, spec: RunSpec, split: str, mask: np.ndarray | None = None) -> tuple[np.ndarray, Frames]:
        data = self.gripper(spec.gripper, spec.preset)
        frames, jhat = getattr(data, split), data.jhat[split]
        if mask is not None:
            frames, jhat = frames.subset(mask), jhat[mask]
        return predict_force(self.force_net(spec), frames, jhat), frames


# ----- the tables ------------------------------------------------------------------------------
def table1(c: Campaign) -> dict:
    rows = {}
    for variant in VARIANTS:
        rows[variant] = {}
        for g in GRIPPERS:
            for train_on in TABLE1_TRAIN_SETS:
                pred, frames = c.predict(RunSpec(g, variant, train_on), "test")
                rows[variant][f"{g}/{train_on}"] = metrics.errors(frames.force, pred)["mse"]
    return rows


def table2(c: Campaign) -> list[dict]:
    rows = []
    for variant, rand in TABLE2:
        pred, frames = c.predict(RunSpec("origami3", variant, random=rand), "test")
        rows.append({"variant": variant, "random": rand or "none", "mse": metrics.errors(frames.force, pred)["mse"]})
    return rows


def _contact_rows(c: Campaign, run: Callable[[str, str], RunSpec], flat_black: bool) -> dict:
    """Contact recall and false contacts per variant, the mean of both designs (and each design)."""
    rows = {}
    for variant in VARIANTS:
        per = []
        for g in GRIPPERS:
            mask = _mask(c.gripper(g).test, ("flat",), "black") if flat_black else None
            pred, frames = c.predict(run(g, variant), "test", mask)
            flags = metrics.contact_flags(pred, frames.episode)
            per.append(metrics.contact_scores(frames.contact, flags, frames.episode, c.dataset.frame_hz))
        rows[variant] = {k: float(np.nanmean([p[k] for p in per])) for k in per[0]}
        rows[variant]["per_gripper"] = dict(zip(GRIPPERS, per))
    return rows


def table3(c: Campaign) -> dict:
    """Table III: trained and tested on flat objects on the black background."""
    return _contact_rows(c, lambda g, v: RunSpec(g, v, "flat", "black"), flat_black=True)


def table3_all(c: Campaign) -> dict:
    """Table III's measures for the Round+Flat networks on every held-out test episode (all backgrounds)."""
    return _contact_rows(c, lambda g, v: RunSpec(g, v), flat_black=False)


def table4(c: Campaign) -> tuple[dict, dict]:
    rows, traces = {}, {}
    for variant in VARIANTS:
        preds, trues, per = [], [], {}
        for g in GRIPPERS:
            pred, frames = c.predict(RunSpec(g, variant), "unseen")
            preds.append(pred)
            trues.append(frames.force)
            per[g] = metrics.errors(frames.force, pred)
            traces.setdefault(g, {"frames": frames})[variant] = pred
        rows[variant] = metrics.errors(np.concatenate(trues), np.concatenate(preds))
        rows[variant]["mape_eps_0.01"] = metrics.errors(np.concatenate(trues), np.concatenate(preds), 0.01)["mape"]
        rows[variant]["per_gripper"] = per
    return rows, traces


@torch.no_grad()
def latency_ms(c: Campaign, variant: str) -> float:
    """Per-frame compute at batch 1 (ms): the force network, plus the joint network where J is used."""
    g = GRIPPERS[0]
    net = c.force_net(RunSpec(g, variant))
    joints = c.joint_nets[(g, "compact")]
    px = preset("compact").image_px
    image = torch.zeros(1, px, px, 3, dtype=torch.uint8)
    pressure = torch.zeros(1)

    def once() -> None:
        j = joints(image) if net.variant.joints else None
        net(image, pressure, j)

    return median_ms(once)


def preset_table(c: Campaign) -> dict:
    """Each preset's accuracy (origami3, Img+P+J, Round+Flat) beside its latency from `bench force`.

    The paper preset is listed with accuracy only where `gripcell train force --preset paper` has
    been run into this campaign: it is too slow to train here as part of every evaluation.
    """
    from app.force_bench import bench

    speed = bench()
    rows = {}
    for name in PRESETS:
        spec = RunSpec("origami3", "img+p+j", preset=name)
        row = {k: speed["presets"][name][k] for k in ("ms_per_frame", "runtime", "parameters", "image_px")}
        joints_path = c.runs / f"joints_origami3_{name}.pt"
        if (c.runs / f"{spec.key}.pt").exists() and joints_path.exists():
            info = load(c.runs / f"{spec.key}.pt", "force", "origami3")[1]["metrics"]
            joints = load(joints_path, "joints", "origami3")[1]["metrics"]
            row |= c.run_metrics(spec) | {"train_frames": info["train_frames"], "train_s": info["train_s"],
                                          "epochs": len(info["history"]), "joint_px": joints["test_px"],
                                          "joint_train_s": joints["train_s"]}
        rows[name] = row
    return {"machine": speed["machine"], "presets": rows}


# ----- figures ---------------------------------------------------------------------------------
def _plt():  # noqa: ANN202
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_traces(frames: Frames, preds: dict[str, np.ndarray], episodes: list[int], path: Path, title: str,
                frame_hz: float) -> None:
    """True against predicted force per variant, one panel per episode (the seed's Figs. 3 and 4)."""
    plt = _plt()
    fig, axes = plt.subplots(len(episodes), 1, figsize=(8, 2.1 * len(episodes)), squeeze=False)
    for ax, ep in zip(axes[:, 0], episodes):
        idx = np.flatnonzero(frames.episode == ep)
        t = np.arange(len(idx)) / frame_hz
        ax.plot(t, frames.force[idx], color="black", lw=2.2, label="true f")
        for name, pred in preds.items():
            ax.plot(t, pred[idx], lw=1.1, label=f"pred f ({name})")
        meta = frames.episodes[ep].meta
        ax.set_title(f"{meta['object']}, {meta['profile']} profile, {meta['background']} background", fontsize=9)
        ax.set_ylabel("force (N)")
    axes[-1, 0].set_xlabel("time (s)")
    axes[0, 0].legend(fontsize=7, ncol=3, loc="upper right")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _pick_episodes(frames: Frames, key: str, values: tuple[str, ...], profiles: tuple[str, ...] | None = None) -> list[int]:
    """The first episode (with some contact) for each value of a metadata key, optionally each with its own profile."""
    picked = []
    for n, v in enumerate(values):
        for i, ep in enumerate(frames.episodes):
            if profiles is not None and ep.meta["profile"] != profiles[n % len(profiles)]:
                continue
            if ep.meta[key] == v and frames.force[frames.episode == i].max() > 0.5:
                picked.append(i)
                break
    return picked


def figures(c: Campaign, traces: dict) -> list[str]:
    from app.collect import PROFILES, UNSEEN_OBJECTS

    names = []
    g = GRIPPERS[0]
    data = c.gripper(g)
    preds = {v: c.predict(RunSpec(g, v), "test")[0] for v in VARIANTS}
    plot_traces(data.test, preds, _pick_episodes(data.test, "profile", PROFILES), c.out / "fig3_test_traces.png",
                f"{g}: test objects, held-out episodes (trained on Round+Flat)", c.dataset.frame_hz)
    names.append("fig3_test_traces.png")
    unseen = traces[g]["frames"]
    plot_traces(unseen, {v: traces[g][v] for v in VARIANTS},
                _pick_episodes(unseen, "object", UNSEEN_OBJECTS, ("slow", "steps", "rapid")),
                c.out / "fig4_unseen_traces.png", f"{g}: unseen objects", c.dataset.frame_hz)
    names.append("fig4_unseen_traces.png")
    import shutil

    for g in GRIPPERS:  # the loss curves of the shipped networks, beside the report
        for src, dst in ((f"{RunSpec(g, 'img+p+j').key}.png", f"loss_origripnet_{g}.png"),
                         (f"joints_{g}_compact.png", f"loss_joints_{g}.png")):
            if (c.runs / src).exists():
                shutil.copyfile(c.runs / src, c.out / dst)
                names.append(dst)
    return names


# ----- the report ------------------------------------------------------------------------------
SEED_TABLE4 = {"img": (0.0808, 0.2315, 16.32), "img+j": (0.0778, 0.2184, 11.34), "img+p": (0.0101, 0.0760, 7.08),
               "img+p+j": (0.0082, 0.0636, 4.31), "p+j": (0.0220, 0.1189, 6.21)}
SEED_TABLE3 = {"img": (87.6, 77.6), "img+j": (89.2, 78.6), "img+p": (90.3, 66.3), "img+p+j": (94.7, 86.2), "p+j": (82.2, 74.6)}


def findings(t1: dict, t3: dict, t4: dict, t3_all: dict) -> list[dict]:
    """The seed's claims, checked on these tables."""
    cases = [k for k in t1["img"] if "/" in k]
    better = sum(t1["img+p+j"][k] < t1["img+p"][k] for k in cases)
    p_gain = np.mean([t1["img"][k] / max(t1["img+p"][k], 1e-12) for k in cases])
    return [
        {"claim": "P helps greatly over Img alone",
         "holds": bool(p_gain > 2 and t4["img+p"]["mse"] < t4["img"]["mse"]),
         "evidence": f"Table I: Img MSE / Img+P MSE = {p_gain:.1f}x on average; Table IV MSE "
                     f"{t4['img']['mse']:.4f} -> {t4['img+p']['mse']:.4f}"},
        {"claim": "Img+P+J beats Img+P",
         "holds": bool(better > len(cases) / 2 and t4["img+p+j"]["mse"] < t4["img+p"]["mse"]),
         "evidence": f"Table I: better in {better} of {len(cases)} cases; Table IV MSE {t4['img+p']['mse']:.4f} -> "
                     f"{t4['img+p+j']['mse']:.4f}"},
        {"claim": "J cuts false contacts",
         "holds": bool(t3["img+p+j"]["false_contact_rate"] < t3["img+p"]["false_contact_rate"]),
         "evidence": f"Table III false-contact rate Img+P {t3['img+p']['false_contact_rate'] * 100:.1f} % -> Img+P+J "
                     f"{t3['img+p+j']['false_contact_rate'] * 100:.1f} %; with the Round+Flat networks on every test "
                     f"episode {t3_all['img+p']['false_contact_rate'] * 100:.1f} % -> "
                     f"{t3_all['img+p+j']['false_contact_rate'] * 100:.1f} %"},
    ]


def data_summary(c: Campaign) -> dict:
    out = {"episodes": len(c.dataset.episodes), "frames": sum(e.frames for e in c.dataset.episodes),
           "frame_hz": c.dataset.frame_hz, "train_frame_stride": c.cfg.frame_stride, "per_gripper": {}}
    for g in GRIPPERS:
        d = c.gripper(g)
        forces = np.concatenate([d.train.force, d.test.force, d.unseen.force])
        out["per_gripper"][g] = {
            "train_frames": len(d.train), "val_frames": len(d.val), "test_frames": len(d.test),
            "unseen_frames": len(d.unseen), "force_max_n": float(forces.max()),
            "force_p95_n": float(np.percentile(forces, 95)),
            "contact_fraction": float(np.mean(np.concatenate([d.train.contact, d.test.contact]))),
        }
    collection = c.dataset.root / "collection.json"
    if collection.exists():
        out["collection"] = json.loads(collection.read_text())
    return out


def run_campaign(data: Path, out: Path, cfg: TrainConfig | None = None, log: Log = stderr_log, ship_to: Path | None = None) -> dict:
    """Train what is missing, evaluate everything, write report.md, report.json and the figures."""
    out.mkdir(parents=True, exist_ok=True)
    c = Campaign(data, out, cfg or TrainConfig(), log)
    t1 = table1(c)
    t2 = table2(c)
    t3 = table3(c)
    t3_all = table3_all(c)
    t4, traces = table4(c)
    for variant in VARIANTS:  # timed last, once nothing else is training
        t1[variant]["ms_per_frame"] = latency_ms(c, variant)
    presets = preset_table(c)
    report = {
        "data": data_summary(c),
        "joints": {g: {k: v for k, v in c.joint_report[(g, "compact")].items() if k != "history"} for g in GRIPPERS},
        "table1": t1, "table2": t2, "table3": t3, "table4": {k: {m: v[m] for m in v if m != "per_gripper"} | {
            "per_gripper": v["per_gripper"]} for k, v in t4.items()},
        "contact": {k: {m: t3[k][m] for m in ("recall_grip", "recall_release", "recall_avg", "false_contact_rate")}
                    for k in t3},
        "table3_all": t3_all,
        "findings": findings(t1, t3, t4, t3_all),
        "presets": presets,
        "train_config": cfg.__dict__ if cfg else TrainConfig().__dict__,
        "figures": figures(c, traces),
    }
    if ship_to is not None:
        report["shipped"] = ship(c, ship_to)
    (out / "report.json").write_text(json.dumps(report, indent=1, default=float))
    (out / "report.md").write_text(markdown(report))
    return report


def _fmt(v: float, digits: int = 4) -> str:
    return "n/a" if v is None or (isinstance(v, float) and np.isnan(v)) else f"{v:.{digits}f}"


def markdown(r: dict) -> str:
    d = r["data"]
    lines = ["# OriGripNet on cell data: seed 000's tables replicated", "",
             "Made by `gripcell eval force`; every figure below comes from that run.", "", "## Data", "",
             f"{d['episodes']} episodes, {d['frames']} frames at {d['frame_hz']:.0f} Hz; training keeps every "
             f"{d['train_frame_stride']}th frame of an episode, testing every frame.", "",
             "| gripper | train | val | test | unseen | force max (N) | force p95 (N) | contact frames |",
             "|---|---|---|---|---|---|---|---|"]
    for g, s in d["per_gripper"].items():
        lines.append(f"| {g} | {s['train_frames']} | {s['val_frames']} | {s['test_frames']} | {s['unseen_frames']} | "
                     f"{s['force_max_n']:.2f} | {s['force_p95_n']:.2f} | {s['contact_fraction'] * 100:.0f} % |")
    if "collection" in d:
        col = d["collection"]
        lines += ["", f"Collection: {col.get('frames_per_s_per_worker', 0):.1f} frames/s per worker, "
                      f"{col.get('frames_per_s', 0):.1f} frames/s on {col.get('workers')} workers ({col.get('machine', '')})."]
    lines += ["", "## Joint network", "", "| gripper | val error (px) | test error (px) | unseen error (px) | train frames |",
              "|---|---|---|---|---|"]
    for g, j in r["joints"].items():
        lines.append(f"| {g} | {j['val_px']:.2f} | {j['test_px']:.2f} | {j['unseen_px']:.2f} | {j['train_frames']} |")
    lines += ["", "Pixels of the 128 px wrist image; labels are the markers' exact projections.", "",
              "## Table I: MSE (N^2) on held-out test-object episodes", ""]
    cols = [k for k in r["table1"]["img"] if "/" in k]
    lines += ["| model | " + " | ".join(cols) + " | ms per frame |", "|---" * (len(cols) + 2) + "|"]
    for v, row in r["table1"].items():
        lines.append(f"| {v} | " + " | ".join(_fmt(row[k]) for k in cols) + f" | {row['ms_per_frame']:.2f} |")
    lines += ["", "Each model is trained on the named ends of one design and tested on the held-out episodes of both "
                  "ends of that design. Time: eager torch at batch 1, compact preset, the joint network included where "
                  "J is used (`gripcell bench force` has the faster ONNX Runtime figures).",
              "", "## Table II: random values in place of P, J or both (origami3, Round+Flat)", "",
              "| model | random | MSE (N^2) |", "|---|---|---|"]
    lines += [f"| {row['variant']} | {row['random']} | {_fmt(row['mse'])} |" for row in r["table2"]]
    lines += ["", "## Table III: contact, flat objects, black background (mean of both designs)", "",
              "| model | recall gripping (%) | recall releasing (%) | avg (%) | false contacts (%) | seed avg (%) |",
              "|---|---|---|---|---|---|"]
    for v, row in r["table3"].items():
        seed = np.mean(SEED_TABLE3[v])
        lines.append(f"| {v} | {row['recall_grip'] * 100:.1f} | {row['recall_release'] * 100:.1f} | "
                     f"{row['recall_avg'] * 100:.1f} | {row['false_contact_rate'] * 100:.1f} | {seed:.1f} |")
    lines += ["", "The same measures for the Round+Flat networks (the shipped kind) on every held-out test episode, all "
                  "backgrounds:", "", "| model | recall gripping (%) | recall releasing (%) | avg (%) | false contacts (%) |",
              "|---|---|---|---|---|"]
    for v, row in r["table3_all"].items():
        lines.append(f"| {v} | {row['recall_grip'] * 100:.1f} | {row['recall_release'] * 100:.1f} | "
                     f"{row['recall_avg'] * 100:.1f} | {row['false_contact_rate'] * 100:.1f} |")
    lines += ["", f"Window: frames within {metrics.CONTACT_WINDOW_S:.0f} s of a true contact change; contact is declared "
                  "by hysteresis (0.10 N on, 0.04 N off) on the estimate; the false-contact rate counts every frame without "
                  "true contact.", "", "## Table IV: unseen objects (cylinder, sphere, cup; never in training)", "",
              "| model | MSE (N^2) | MAE (N) | MAPE (%) | MAPE, eps 0.01 N (%) | seed MSE / MAE / MAPE |",
              "|---|---|---|---|---|---|"]
    for v, row in r["table4"].items():
        s = SEED_TABLE4[v]
        lines.append(f"| {v} | {_fmt(row['mse'])} | {_fmt(row['mae'])} | {row['mape']:.2f} | {row['mape_eps_0.01']:.2f} | "
                     f"{s[0]} / {s[1]} / {s[2]} |")
    lines += ["", f"MAPE floors |true force| at {metrics.MAPE_EPS_N} N (the seed's epsilon for zero force). Both designs "
                  "pooled, each on its own networks.", "", "## The seed's findings", ""]
    for f in r["findings"]:
        lines.append(f"- **{f['claim']}**: {'holds' if f['holds'] else 'does not hold'} ({f['evidence']}).")
    lines += ["", "Where a finding fails, compare the Round+Flat column and Table IV with the one-end columns: a network "
                  "trained on one end of the test object is tested on both, and with about 4,000 frames no image network "
                  "carries over to the other end (P+J, which sees no image, does). Table III's protocol trains on flat "
                  "objects on black only (about 1,300 frames), where every image network reads 0.1 N or more on many "
                  "no-contact frames; the Round+Flat networks show the seed's effect of J on false contacts."]
    lines += ["", "## Presets: accuracy against speed (origami3, Img+P+J, Round+Flat)", "",
              "| preset | input (px) | parameters | ms per frame | runtime | test MSE | unseen MSE | unseen MAE (N) | "
              "unseen MAPE (%) | joint error (px) | train frames x epochs | train time, both networks (s) |", "|---" * 12 + "|"]
    for name, p in r["presets"]["presets"].items():
        train_s = p.get("train_s", 0.0) + p.get("joint_train_s", 0.0)
        acc = (f"{_fmt(p['test_mse'])} | {_fmt(p['unseen_mse'])} | {_fmt(p['unseen_mae'], 3)} | {p['unseen_mape']:.2f} | "
               f"{p['joint_px']:.2f} | {p['train_frames']} x {p['epochs']} | {train_s:.0f}") if "test_mse" in p else \
            "not trained here | | | | | |"
        lines.append(f"| {name} | {p['image_px']} | {p['parameters']:,} | {p['ms_per_frame']:.2f} | {p['runtime']} | {acc} |")
    lines += ["", f"Latency from `gripcell bench force` on {r['presets']['machine']}: joint network plus force network at "
                  "batch 1, the best of eager torch and ONNX Runtime at 1 and 2 threads.", "", "## Figures", ""]
    lines += [f"![{name}]({name})" for name in r["figures"]]
    return "\n".join(lines) + "\n"


# ----- the shipped weights and their quick check -----------------------------------------------
SHIP_COMMANDS = ["gripcell collect force --out data/force --workers 2",
                 "gripcell collect force --out data/force --suite fragile --workers 2",
                 "gripcell eval force --data data/force --out reports/force --ship"]
QUICK_EPISODES = 6  # held-out test-object episodes per gripper in the quick set, beside one per unseen object
QUICK_FRAGILE_EPISODES = 8  # ... and held-out fragile-suite episodes, where the gripper has them
SHIP_TRAIN_ON = {"origami3": "round+flat+fragile", "origami2": "round+flat"}  # origami3 grips the fragile suite


def _quick_episodes(c: Campaign, g: str) -> list:
    from app.collect import PROFILES, UNSEEN_OBJECTS

    test = [e for e in c.dataset.select(gripper=g, category="test") if split_of(e.id) == "test"]
    picked = [next(e for e in test if e.meta["profile"] == p) for p in PROFILES][:QUICK_EPISODES]
    picked += [e for e in test if e not in picked][: QUICK_EPISODES - len(picked)]
    unseen = c.dataset.select(gripper=g, category="unseen")
    picked += [next(e for e in unseen if e.meta["object"] == o) for o in UNSEEN_OBJECTS]
    fragile = [e for e in c.dataset.select(gripper=g, category="fragile") if split_of(e.id) == "test"]
    return picked + fragile[:QUICK_FRAGILE_EPISODES]


NOISE_EDGES_N = (0.0, 0.05, 0.3, 1.0, 2.0, 4.0, 8.0)  # bins of the estimate (N) the error is measured in


def noise_model(pred: np.ndarray, true: np.ndarray) -> dict:
    """The estimate's RMS error (N) per bin of the estimate itself: the force observer's measurement noise."""
    idx = np.digitize(pred, NOISE_EDGES_N[1:])
    sigma = []
    for b in range(len(NOISE_EDGES_N)):
        err = (pred - true)[idx == b]
        sigma.append(float(np.sqrt(np.mean(err**2))) if len(err) >= 10 else float("nan"))
    sigma = np.array(sigma)
    sigma = np.where(np.isnan(sigma), np.nanmax(sigma), sigma)  # a sparse bin takes the worst
    return {"noise_edges_n": list(NOISE_EDGES_N), "noise_sigma_n": [float(v) for v in sigma]}


def _held_out_noise(c: Campaign, spec: RunSpec) -> dict:
    """The noise model of a shipped network where the force-limited controller uses it: the fragile suite's
    held-out frames (the test objects' where a design has none), in steady grips (force changed < 0.05 N
    since the last frame). Fast transients are the Kalman filter's motion model's to follow."""
    data = c.gripper(spec.gripper, spec.preset)
    split = "fragile_test" if len(data.fragile_test) else "test"
    pred, frames = c.predict(spec, split)
    steady = np.ones(len(frames), bool)
    for ep in np.unique(frames.episode):
        idx = np.flatnonzero(frames.episode == ep)
        steady[idx[1:]] = np.abs(np.diff(frames.force[idx])) < STEADY_N
    return noise_model(pred[steady], frames.force[steady]) | {"noise_frames": int(steady.sum()), "noise_split": split}


STEADY_N = 0.05  # a frame whose true force moved less than this since the last is a steady grip (N)


def _write_quick_set(c: Campaign, dest: Path) -> None:
    """quick_set.npz: per gripper (keys `<gripper>__<array>`), the shards' arrays of its quick episodes."""
    arrays, names = {}, []
    for g in GRIPPERS:
        parts: dict[str, list] = {k: [] for k in ("rgb", "pressure_pa", "force_n", "contact", "keypoints_px", "episode")}
        for ep in _quick_episodes(c, g):
            a = c.dataset.load(ep)
            for k in ("rgb", "pressure_pa", "force_n", "contact", "keypoints_px"):
                parts[k].append(a[k])
            parts["episode"].append(np.full(ep.frames, len(names)))
            names.append(ep.id)
        arrays |= {f"{g}__{k}": np.concatenate(v) for k, v in parts.items()}
    np.savez_compressed(dest / "quick_set.npz", names=np.array(names), grippers=np.array(GRIPPERS), **arrays)


def evaluate_quick(weights_dir: Path) -> dict:
    """The shipped networks' errors on the quick set, per gripper."""
    from app.collect import FRAME_HZ
    from perception.force.errors import WeightsError
    from perception.force.origripnet import load_shipped
    from perception.force.preprocess import CAMERA_PX, PRESSURE_SCALE_PA, prepare_image

    path = weights_dir / "quick_set.npz"
    if not path.exists():
        raise WeightsError(f"{path}: the quick held-out set is missing")
    out = {}
    with np.load(path) as q:
        for g in (str(g) for g in q["grippers"]):
            model = load_shipped(g, weights_dir)
            frames = Frames(np.stack([prepare_image(im, model.image_px) for im in q[f"{g}__rgb"]]),
                            (q[f"{g}__pressure_pa"] / PRESSURE_SCALE_PA).astype(np.float32),
                            (q[f"{g}__keypoints_px"] / CAMERA_PX).astype(np.float32), q[f"{g}__force_n"],
                            q[f"{g}__contact"], q[f"{g}__episode"], [])
            jhat = predict_joints(model.joints, frames)
            pred = predict_force(model.force, frames, jhat)
            row = metrics.errors(frames.force, pred)
            flags = metrics.contact_flags(pred, frames.episode)
            row |= metrics.contact_scores(frames.contact, flags, frames.episode, FRAME_HZ)
            row["joint_px"] = float(np.linalg.norm((jhat - frames.joints) * CAMERA_PX, axis=-1).mean())
            out[g] = row
    return out


def ship(c: Campaign, dest: Path, commands: list[str] = SHIP_COMMANDS) -> dict:
    """Copy the compact OriGripNet of each design into `dest` with the quick set and its metrics."""
    import shutil

    dest.mkdir(parents=True, exist_ok=True)
    manifest: dict = {"commands": commands, "grippers": {}, "files": {}}
    for g in GRIPPERS:
        spec = RunSpec(g, "img+p+j", SHIP_TRAIN_ON[g])
        c.force_net(spec)
        files = {"force": f"origripnet_{g}.pt", "joints": f"joints_{g}.pt"}
        shutil.copyfile(c.runs / f"{spec.key}.pt", dest / files["force"])
        shutil.copyfile(c.runs / f"joints_{g}_compact.pt", dest / files["joints"])
        manifest["grippers"][g] = files | {"campaign": c.run_metrics(spec)} | _held_out_noise(c, spec)
    _write_quick_set(c, dest)
    for name in sorted(p.name for p in dest.iterdir() if p.suffix in (".pt", ".npz")):
        manifest["files"][name] = sha256_file(dest / name)
    (dest / "manifest.json").write_text(json.dumps(manifest, indent=1))
    manifest["quick"] = evaluate_quick(dest)
    (dest / "manifest.json").write_text(json.dumps(manifest, indent=1))
    return manifest


QUICK_TOLERANCE = 1e-3  # relative (and absolute, for zero) difference allowed from the recorded metrics


def quick_check(weights_dir: Path | None = None) -> dict:
    """Re-measure the shipped weights on the quick set and compare with what the manifest recorded."""
    from perception.force.origripnet import WEIGHTS_DIR, read_manifest

    weights_dir = weights_dir or WEIGHTS_DIR
    start = time.perf_counter()
    recorded = read_manifest(weights_dir).get("quick", {})
    measured = evaluate_quick(weights_dir)
    lines, ok = [], bool(recorded)
    for g, row in measured.items():
        for k in ("mse", "mae", "mape", "recall_grip", "recall_release", "false_contact_rate", "joint_px"):
            want = recorded.get(g, {}).get(k)
            good = want is not None and abs(row[k] - want) <= QUICK_TOLERANCE * max(abs(want), 1.0)
            ok &= good
            lines.append(f"{g} {k:<19} {row[k]:10.4f}  recorded {want if want is None else f'{want:.4f}'}"
                         f"  {'ok' if good else 'MISMATCH'}")
    lines.append(f"quick check {'passed' if ok else 'FAILED'} in {time.perf_counter() - start:.1f} s")
    return {"ok": ok, "measured": measured, "recorded": recorded, "lines": lines}
