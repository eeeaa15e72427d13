"""`gripcell eval force`: seed 000's Tables I to IV and Figs. 3 and 4, replicated on cell data.

The campaign trains every network the tables need (cached under OUT/runs, so a rerun only
evaluates), then writes OUT/report.md, OUT/report.json and the plots beside them. The networks are
app.force.campaign's, the tables app.force.tables', the shipped weights app.force.shipped's.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from app.force.campaign import GRIPPERS, Campaign, RunSpec
from app.force.shipped import ship
from app.force.tables import data_summary, findings, latency_ms, preset_table, table1, table2, table3, table3_all, table4
from perception.force import metrics
from perception.force.nets import VARIANTS
from perception.force.train import Frames, Log, TrainConfig, stderr_log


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
    from app.force.collect import PROFILES, UNSEEN_OBJECTS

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

