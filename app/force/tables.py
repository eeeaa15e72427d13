"""The seed's Tables I to IV on a force campaign, the presets' accuracy against speed, and the seed's findings.

- Table I: each variant trained on Round, Flat and Round+Flat test objects of one gripper design,
  tested on the held-out episodes of both ends; MSE and compute time per frame.
- Table II: random values fed in place of P, J or both (origami3, Round+Flat).
- Table III: contact recall on gripping and on releasing, trained and tested on flat objects on
  the black background, with the false-contact rate.
- Table IV: the unseen cylinder, sphere and cup (never in training): MSE, MAE and MAPE.
"""

from __future__ import annotations

import json
from collections.abc import Callable

import numpy as np
import torch

from app.force.bench import median_ms
from app.force.campaign import GRIPPERS, Campaign, RunSpec, episode_mask
from perception.force import metrics
from perception.force.nets import PRESETS, VARIANTS, preset
from perception.force.weights import load

TABLE1_TRAIN_SETS = ("round", "flat", "round+flat")  # the seed's Table I columns
TABLE2 = (("img", ""), ("img+p", "p"), ("img+p+j", "p+j"), ("img+p+j", "p"), ("img+p+j", "j"), ("img+p+j", ""))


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
            mask = episode_mask(c.gripper(g).test, ("flat",), "black") if flat_black else None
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
    from app.force.bench import bench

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

