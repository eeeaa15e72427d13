"""The LSTM evaluation's report: the seed's Tables 3 to 6 and 8 beside its own figures, force traces (its Figs. 5
to 7), the hysteresis between loading and unloading, and the training losses (its Fig. 9)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

SEED_TABLES = {  # seed 002: average MSE (N^2) and PSNR (dB) per test set, and the average (Tables 3 to 6 and 8)
    "sponge": {"mse": 0.0032, "psnr_db": 25.37, "rows": [0.0021, 0.0039, 0.0030, 0.0035]},
    "bottle": {"mse": 0.031, "psnr_db": 15.37, "rows": [0.040, 0.018, 0.025, 0.042]},  # the PET bottle
    "tissue": {"mse": 0.010, "psnr_db": 20.59, "rows": [0.014, 0.009, 0.007, 0.012]},  # the human arm
    "normal": {"mse": 0.015, "psnr_db": 18.44}, "light": {"mse": 0.037, "psnr_db": 14.62},
    "pose": {"mse": 0.019, "psnr_db": 17.62},
}
TABLE_OF = {"sponge": 3, "bottle": 4, "tissue": 5}


def summary(result: dict) -> dict:
    """The JSON the command prints: per material and per variation the LSTM's MSE and PSNR, the single-frame
    network's beside it, and the hysteresis figures."""
    def brief(m: dict) -> dict:
        return {k: m[k] for k in ("mse", "psnr_db", "force_var_n2", "mse_of_var")}

    mats = {name: brief(m) | {"rows": m["rows"], "single_frame": brief(m["single_frame"]),
                              "hysteresis": m["hysteresis"]} for name, m in result["materials"].items()}
    var = {v: brief(m) | {"rows": m["rows"], "single_frame": brief(m["single_frame"])}
           for v, m in result["variations"].items()}
    return {"materials": mats, "variations": var}


def _rows_md(name: str, m: dict) -> list[str]:
    seed = SEED_TABLES.get(name, {}).get("rows")
    lines = ["| test set | MSE (N^2) | PSNR (dB) | single frame MSE | seed's MSE |", "|---|---|---|---|---|"]
    for k, row in enumerate(m["rows"]):
        single = m["single_frame"]["rows"][k]["mse"]
        lines.append(f"| {row['test_set']} | {row['mse']:.4f} | {row['psnr_db']:.2f} | {single:.4f} | "
                     f"{seed[k] if seed else '-'} |")
    lines.append(f"| average | {m['mse']:.4f} | {m['psnr_db']:.2f} | {m['single_frame']['mse']:.4f} | "
                 f"{SEED_TABLES.get(name, {}).get('mse', '-')} |")
    return lines


def markdown(result: dict, header: str) -> str:
    """The report as Markdown."""
    out = [header, ""]
    for name, m in result["materials"].items():
        number = TABLE_OF.get(name)
        out += [f"## {name}" + (f" (the seed's Table {number})" if number else ""), "", *_rows_md(name, m), ""]
    out += ["## Average per material (the seed's Table 6)", "",
            "| material | MSE (N^2) | PSNR (dB) | single frame MSE | seed's MSE | seed's PSNR | test forces' variance "
            "(N^2) | MSE / variance, LSTM | single frame |", "|---|---|---|---|---|---|---|---|---|"]
    for name, m in result["materials"].items():
        s = SEED_TABLES.get(name, {})
        out.append(f"| {name} | {m['mse']:.4f} | {m['psnr_db']:.2f} | {m['single_frame']['mse']:.4f} | "
                   f"{s.get('mse', '-')} | {s.get('psnr_db', '-')} | {m['force_var_n2']:.3f} | {m['mse_of_var']:.4f} | "
                   f"{m['single_frame']['mse_of_var']:.4f} |")
    if result["variations"]:
        out += ["", "## Variations on the tube (the seed's Table 8)", "",
                "| variation | MSE (N^2) | PSNR (dB) | single frame MSE | seed's MSE | seed's PSNR |",
                "|---|---|---|---|---|---|"]
        for v, m in result["variations"].items():
            s = SEED_TABLES[v]
            out.append(f"| {v} | {m['mse']:.4f} | {m['psnr_db']:.2f} | {m['single_frame']['mse']:.4f} | {s['mse']} | "
                       f"{s['psnr_db']} |")
    out += ["", "## Hysteresis: loading against unloading (test frames in contact)", "",
            "| material | frames loading / unloading | LSTM RMSE loading / unloading (N) | single frame RMSE loading / "
            "unloading (N) | load-cell gap at equal travel (N) | LSTM gap | single-frame gap |", "|---|---|---|---|---|---|---|"]
    for name, m in result["materials"].items():
        h = m["hysteresis"]
        gaps = {k: np.mean([b[k] for b in h["bins"]]) if h["bins"] else float("nan")
                for k in ("truth_gap_n", "lstm_gap_n", "single_gap_n")}
        out.append(f"| {name} | {h['loading']['frames']} / {h['unloading']['frames']} | "
                   f"{h['loading']['lstm_rmse_n']:.3f} / {h['unloading']['lstm_rmse_n']:.3f} | "
                   f"{h['loading']['single_rmse_n']:.3f} / {h['unloading']['single_rmse_n']:.3f} | "
                   f"{gaps['truth_gap_n']:.3f} | {gaps['lstm_gap_n']:.3f} | {gaps['single_gap_n']:.3f} |")
    return "\n".join(out) + "\n"


def _plt():  # noqa: ANN202
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_traces(result: dict, path: Path) -> None:
    """The first trial's four test sets per material: the load cell, the LSTM and the single-frame network."""
    plt = _plt()
    names = [n for n in result["raw"] if n != "variations"]  # the materials in the report's order
    fig, axes = plt.subplots(len(names), 4, figsize=(16, 2.6 * len(names)), squeeze=False)
    for row, name in zip(axes, names):
        for ax, t in zip(row, result["raw"][name][0]["tests"]["normal"]):
            ax.plot(t.stamp_s, t.truth_n, "b-", lw=1.2, label="load cell")
            ax.plot(t.stamp_s, t.lstm_n, "r:", lw=1.4, label="LSTM")
            ax.plot(t.stamp_s, t.single_n, color="0.6", lw=0.8, label="single frame")
            ax.set_title(f"{name}: {t.set_id}", fontsize=9)
            ax.set_xlabel("s")
        row[0].set_ylabel("force (N)")
    axes[0][0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def plot_hysteresis(result: dict, path: Path) -> None:
    """Force against the stage's travel over the first trial's first test set per material: loading (dark) and
    unloading (light) in their own colours, for the load cell, the LSTM and the single-frame network."""
    plt = _plt()
    names = list(result["materials"])
    fig, axes = plt.subplots(1, len(names), figsize=(4.2 * len(names), 3.8), squeeze=False)
    for ax, name in zip(axes[0], names):
        t = result["raw"][name][0]["tests"]["normal"][0]
        mm = 1e3 * t.stage_m
        for sel, (c_cell, c_lstm, c_single), label in ((t.loading, ("b", "r", "0.25"), "loading"),
                                                        (~t.loading, ("c", "orange", "0.65"), "unloading")):
            ax.plot(mm[sel], t.truth_n[sel], ls="none", color=c_cell, marker=".", ms=2, label=f"load cell, {label}")
            ax.plot(mm[sel], t.lstm_n[sel], ls="none", color=c_lstm, marker="x", ms=2, label=f"LSTM, {label}")
            ax.plot(mm[sel], t.single_n[sel], ls="none", color=c_single, marker="+", ms=2, label=f"single, {label}")
        ax.set_title(name)
        ax.set_xlabel("stage travel (mm)")
    axes[0][0].set_ylabel("force (N)")
    axes[0][0].legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def plot_losses(result: dict, path: Path) -> None:
    """Training loss per epoch of each material's trials (the seed's Fig. 9)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4))
    for name, trials in result["raw"].items():
        for k, t in enumerate(trials):
            ax.plot(t["curves"]["lstm"]["train_mse"], lw=0.8, color=f"C{list(result['raw']).index(name)}",
                    label=name if k == 0 else None)
    ax.set_yscale("log")
    ax.set_xlabel("epoch")
    ax.set_ylabel("training MSE (N^2)")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def write(result: dict, out: Path, header: str) -> list[Path]:
    """lstm.md, lstm.json and the figures into out."""
    import json

    out.mkdir(parents=True, exist_ok=True)
    files = [out / "lstm.md", out / "lstm.json", out / "traces.png", out / "hysteresis.png", out / "losses.png"]
    files[0].write_text(markdown(result, header))
    files[1].write_text(json.dumps(summary(result), indent=1))
    plot_traces(result, files[2])
    plot_hysteresis(result, files[3])
    plot_losses(result, files[4])
    return files
