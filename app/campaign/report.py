"""A campaign's summary from its results database: success by category, gripper and force source, failure
reasons, the true peak force against the limit; as Markdown, JSON and a plot in the campaign's folder."""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

import numpy as np

from app.campaign.store import StoredRun


def summary(rows: list[StoredRun]) -> dict:
    """Counts and success rates by each grouping; the failure reasons, most common first."""
    done = [r.figures for r in rows if r.status == "done"]

    def rate(group: list[dict]) -> dict:
        ok = [g.get("outcome") == "success" for g in group]
        return {"runs": len(group), "success": float(np.mean(ok)) if ok else float("nan")}

    out: dict = {"runs": len(rows), "finished": len(done), "failed_runs": len(rows) - len(done), "all": rate(done)}
    for field in ("category", "gripper", "force_source", "fault_asked", "object"):
        out[f"by_{field}"] = {str(k): rate([d for d in done if d.get(field) == k])
                              for k in sorted({d.get(field) for d in done}, key=str)}
    out["breaks"] = int(sum(bool(d.get("broken")) for d in done))
    out["over_limit"] = int(sum(d.get("force_limit_n") is not None and (d.get("peak_force_true_n") or 0) >
                                d["force_limit_n"] for d in done))
    reasons = Counter(d.get("reason", "?") for d in done if d.get("outcome") != "success")
    reasons.update(f"run failed: {r.reason}" for r in rows if r.status != "done")
    out["failure_reasons"] = reasons.most_common(12)
    out["wall_s_per_run"] = float(np.mean([r.wall_s for r in rows if r.status == "done"])) if done else float("nan")
    return out


def markdown(s: dict, header: str) -> str:
    lines = [f"# Campaign {header}", "", f"{s['finished']} of {s['runs']} runs finished ({s['failed_runs']} failed to "
             f"run); success {_pct(s['all']['success'])}; {s['breaks']} broken; {s['over_limit']} over the force "
             f"limit; {s['wall_s_per_run']:.1f} s of worker time per run", ""]
    for field in ("category", "gripper", "force_source", "fault_asked"):
        groups = s[f"by_{field}"]
        if len(groups) > 0:
            lines += [f"| {field.replace('_asked', '')} | runs | success |", "|---|---|---|"]
            lines += [f"| {k} | {v['runs']} | {_pct(v['success'])} |" for k, v in groups.items()] + [""]
    lines += ["| failure reason | runs |", "|---|---|"] + [f"| {r} | {n} |" for r, n in s["failure_reasons"]]
    return "\n".join(lines) + "\n"


def write_report(rows: list[StoredRun], out: Path, header: str) -> dict:
    """campaign.md, campaign.json and campaign.png (success per group, peak force over the limit) in `out`."""
    s = summary(rows)
    (out / "campaign.json").write_text(json.dumps(s, indent=1))
    (out / "campaign.md").write_text(markdown(s, header))
    _plot([r.figures for r in rows if r.status == "done"], s, out / "campaign.png")
    return s


def _plot(done: list[dict], s: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4))
    groups = {f"{k}": v["success"] * 100 for field in ("category", "gripper", "force_source")
              for k, v in s[f"by_{field}"].items()}
    a.barh(list(groups), list(groups.values()), color="tab:blue")
    a.set_xlabel("success (%)")
    a.set_xlim(0, 100)
    ratio = [d["peak_force_true_n"] / d["force_limit_n"] for d in done if d.get("force_limit_n")]
    b.hist(ratio, bins=20, color="tab:orange")
    b.axvline(1.0, color="red", label="the limit")
    b.set_xlabel("peak true grip force / force limit")
    b.set_ylabel("runs")
    b.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _pct(x: float) -> str:
    return "-" if not np.isfinite(x) else f"{100 * x:.1f} %"
