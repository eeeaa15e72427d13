"""`gripcell eval planner`'s report: Table I and the margins as Markdown, the plots, the examples, the command.

The evaluation itself (poses, Pred and G/H, the grippable probe, the summaries) is app.planner.evaluation.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import cv2
import numpy as np

from app.errors import EXIT_FAILED, EXIT_OK, BadInput
from app.machine import machine
from app.planner.data import CATEGORIES, CATEGORY_TITLES, GRIPPER_NAMES, evaluation_objects, held_out_images
from app.planner.evaluation import (
    METHOD_TITLES,
    METHODS,
    PAIRS,
    aggregate,
    category_margins,
    pose_outcome,
    pose_records,
    rectangle_accuracy,
    run_evaluation,
    summary,
)


def table_markdown(table: dict) -> str:
    """Table I: Pred and G/H per category and method; G/H on the poses the method's gripper can grip."""
    head = "| category | poses | " + " | ".join(f"{METHOD_TITLES[m]} Pred % | G/H % | on grippable %" for m in METHODS) + \
           " | grippable poses (jamming, parallel) | auto G/H % |"
    lines = [head, "|---" * (4 + 3 * len(METHODS)) + "|"]
    for cat, e in table.items():
        if not e["poses"]:
            continue
        cells = " | ".join(f"{e[m]['pred']:.1f} | {e[m]['gh']:.1f} | {e[m]['gh_grippable']:.1f}" for m in METHODS)
        grip = ", ".join(str(e[f"{g}_grippable_poses"]) for g in GRIPPER_NAMES)
        lines.append(f"| {CATEGORY_TITLES.get(cat, 'All')} | {e['poses']} | {cells} | {grip} | {e['auto_gh']:.1f} |")
    return "\n".join(lines)


def margins_markdown(margins: dict) -> str:
    """The category-averaged margins, as the seed states its 18 %."""
    return (f"Averaged over the {len(margins['categories'])} categories ({', '.join(margins['categories'])}), each "
            f"weighing the same as in the seed's Table I: jamming with learning minus the centroid "
            f"{margins['jamming_learning_minus_centroid']:+.1f} points of Grasp-and-Hold "
            f"({margins['jamming_learning_minus_centroid_grippable']:+.1f} on the poses the bed can grip, over "
            f"{len(margins['grippable_categories'])} categories; a planner that held every pose the bed can grip "
            f"would reach {margins['jamming_ceiling_minus_centroid']:+.1f}); auto minus always-jamming "
            f"{margins['auto_minus_always_jamming']:+.1f}, auto minus always-parallel "
            f"{margins['auto_minus_always_parallel']:+.1f}.")


def paired_markdown(pairs: dict) -> str:
    """The pose-by-pose comparisons of `paired`, one sentence."""
    return "Pose by pose on the evaluation set: " + "; ".join(
        f"{PAIRS[k][2]} held {v['won']} poses the other lost and lost {v['lost']} it held (sign test p = "
        f"{v['sign_test_p']:.2g})" for k, v in pairs.items()) + "."


def closed_loop_markdown(c: dict) -> str:
    """The rigid heads' force loops (`closed_loop`), one sentence."""
    bed, worst = c["bed"], c["bed"]["worst_pct"]
    jaws = "no jaws' run kept its forces" if c["jaws_peak_true_n"] is None else (
        f"the jaws' highest true grip force {c['jaws_peak_true_n']:.1f} N against their {c['jaws_limit_n']:.1f} N limit "
        f"({c['jaws_over_limit']} of {c['jaws_runs']} runs over it)")
    return (f"The force loops: the bed's press settled within 15 % of its target in {bed['within']} of its "
            f"{bed['presses']} presses (worst {'-' if worst is None else f'{worst:.0f} %'}); {jaws}.")


def per_object_markdown(poses: list[dict]) -> str:
    """Per object: G/H of each method over its poses, the centroid on or off the object, the choice."""
    lines = ["| object | category | " + " | ".join(METHOD_TITLES[m] for m in METHODS) +
             " | centroid on object | auto picked |", "|---" * (4 + len(METHODS)) + "|"]
    names = list(dict.fromkeys(p["object"] for p in poses))
    for name in names:
        rows = [p for p in poses if p["object"] == name]
        cells = " | ".join(f"{sum(r['methods'][m]['gh'] for r in rows)}/{len(rows)}" for m in METHODS)
        on = sum(r["centroid_on_object"] for r in rows)
        picked = ", ".join(r["chosen"] for r in rows)
        lines.append(f"| {name} | {rows[0]['category']} | {cells} | {on}/{len(rows)} | {picked} |")
    return "\n".join(lines)


def plot(table: dict, path: Path, title: str) -> None:
    """Grasp-and-Hold by category, one bar per method."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cats = [c for c in (*CATEGORIES, "all") if table[c]["poses"]]
    x = np.arange(len(cats))
    fig, ax = plt.subplots(figsize=(8, 4.0))
    for k, m in enumerate(METHODS):
        ax.bar(x + (k - 1.5) * 0.2, [table[c][m]["gh"] for c in cats], 0.2, label=METHOD_TITLES[m])
    ax.bar(x + 1.5 * 0.2, [table[c]["auto_gh"] for c in cats], 0.2, label="auto")
    ax.set_xticks(x, [CATEGORY_TITLES.get(c, "All") for c in cats])
    ax.set_ylabel("Grasp and Hold (%)")
    ax.set_ylim(0, 105)
    ax.set_title(title)
    ax.legend(fontsize=8, ncol=4, loc="upper center", bbox_to_anchor=(0.5, -0.1), frameon=False)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def examples(poses: list[dict], path: Path) -> None:
    """A grid of overhead images with the learned (green: jamming, blue: parallel) and centroid (red) rectangles."""
    from perception.grasp.rect import GraspRect

    tiles = []
    colours = {"jamming_learning": (40, 200, 40), "jamming_centroid": (230, 40, 40), "parallel_learning": (40, 90, 240)}
    for p in poses[:24]:
        img = cv2.resize(p["rgb"], (256, 256), interpolation=cv2.INTER_NEAREST)
        for m, colour in colours.items():
            r = p["methods"][m]["rect"]
            if r is not None:
                pts = np.round(GraspRect(*r).corners() * 2).astype(np.int32)
                cv2.polylines(img, [pts], True, colour, 2)
        cv2.putText(img, p["object"].split("/")[-1].replace(".urdf", ""), (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.4,
                    (0, 0, 0), 1)
        tiles.append(img)
    while len(tiles) % 6:
        tiles.append(np.full((256, 256, 3), 255, np.uint8))
    grid = np.concatenate([np.concatenate(tiles[i:i + 6], axis=1) for i in range(0, len(tiles), 6)], axis=0)
    cv2.imwrite(str(path), cv2.cvtColor(grid, cv2.COLOR_RGB2BGR))


def evaluate_command(args: argparse.Namespace) -> int:
    """Run the evaluation; print the table (or JSON) and write report, plots and recording to --out."""
    from app.campaign.commands import engine_from
    from app.campaign.store import resumable_store
    from app.run.recorder import save_planner_report
    from perception.grasp.weights import PlannerWeightsError, load_weights

    out = args.out or Path("reports/planner")
    args.trials = args.trials or 3
    try:
        load_weights(GRIPPER_NAMES)
    except PlannerWeightsError as err:
        raise BadInput(str(err)) from None
    objects = [o for o in evaluation_objects(args.objects) if not (args.no_shapes and o.startswith("shape-"))]
    if not objects:
        raise BadInput("nothing to evaluate: --objects 0 with --no-shapes")
    held_out = held_out_images(args.labels)  # a bad set fails before the long part, not after
    earlier = earlier_poses(args.against) if args.against is not None else None  # ... and so does a bad --against
    start = time.perf_counter()
    out.mkdir(parents=True, exist_ok=True)
    store = resumable_store(out / "eval_runs.sqlite", args.resume)  # each pose as it ends: --resume goes on from here
    kept = len(store.finished())  # poses an earlier run left for --resume: their time is not this run's
    try:
        poses = run_evaluation(objects, args.trials, args.hold_s, engine_from(args), store=store)
    except RuntimeError as err:  # Ray missing or unreachable, or poses that failed to run (kept for --resume)
        print(f"gripcell: {err}", file=sys.stderr)
        return EXIT_FAILED
    finally:
        store.close()
    urdf = [p for p in poses if not p["object"].startswith("shape-")]
    shapes = [p for p in poses if p["object"].startswith("shape-")]
    result = summary(urdf)
    result["rectangle"] = rectangle_accuracy(held_out, load_weights(GRIPPER_NAMES)) | {"source": str(
        args.labels or "the rankers' shipped held-out set")}
    result["rectangle_accuracy"] = result["rectangle"]["mean"]
    result["shapes"] = summary(shapes)
    combined_table = aggregate(poses)
    result["combined"] = summary(poses)  # the evaluation set and the cell's shapes together
    result["by_category"] = category_margins(combined_table)
    result.update({"hold_s": args.hold_s, "trials": args.trials, "wall_s": time.perf_counter() - start,
                   "resumed_poses": kept, "machine": machine(), "through": "loop"})  # every method ran through the one loop
    if earlier is not None:
        result["against"] = against(urdf, earlier, args.against)
    out.mkdir(parents=True, exist_ok=True)
    urdf_table, shape_table = aggregate(urdf), aggregate(shapes)
    report = (f"# gripcell eval planner --objects {args.objects} --trials {args.trials} --hold-s {args.hold_s:g}\n\n"
              f"{machine()}, {result['wall_s']:.0f} s{_resumed(kept, out)}\n\n## Evaluation set: random_urdfs 500-699 "
              f"({result['objects']} objects, {result['poses']} poses)\n\n{table_markdown(urdf_table)}\n\n"
              f"## The cell's evaluation shapes (sizes never trained on)\n\n{table_markdown(shape_table)}\n\n"
              f"{per_object_markdown(shapes)}\n\n## Both together, by category (the seed's comparison)\n\n"
              f"{table_markdown(combined_table)}\n\n{margins_markdown(result['by_category'])}\n\n"
              f"{paired_markdown(result['paired'])}\n\n{closed_loop_markdown(result['closed_loop'])}\n\n"
              f"{against_markdown(result.get('against'))}"
              f"## Summary\n\n```json\n"
              f"{json.dumps({k: v for k, v in result.items() if k not in ('shapes', 'combined')}, indent=1)}\n```\n\n"
              f"## Every evaluation object\n\n{per_object_markdown(urdf)}\n")
    (out / "planner.md").write_text(report)
    (out / "planner.json").write_text(json.dumps(
        {**result, "table": urdf_table, "shape_table": shape_table, "combined_table": combined_table,
         "pose_results": pose_records(poses)}, indent=1))
    plot(urdf_table, out / "planner.png", "random_urdfs 500-699")
    plot(shape_table, out / "planner_shapes.png", "the cell's evaluation shapes")
    plot(combined_table, out / "planner_categories.png", "both together, by category")
    examples(shapes + urdf, out / "examples.png")
    save_planner_report(out / "planner.rrd", report, urdf_table, poses)
    if args.json:
        print(json.dumps({k: v for k, v in result.items()}))
    else:
        print(table_markdown(urdf_table))
        print(f"\nshapes:\n{table_markdown(shape_table)}")
        print(f"\nauto {result['auto_gh']:.1f} % vs always jamming {result['always_jamming_gh']:.1f} %, always "
              f"parallel {result['always_parallel_gh']:.1f} %; rectangle metric {result['rectangle_accuracy']:.1f} %; "
              f"plan {result['plan_time_s']:.3f} s per image (max {result['plan_time_max_s']:.3f}); "
              f"{result['wall_s']:.0f} s on {machine()}; report in {out}/planner.{{md,json,png,rrd}}")
        print(margins_markdown(result["by_category"]))
        print(paired_markdown(result["paired"]))
        print(closed_loop_markdown(result["closed_loop"]))
        print(against_markdown(result.get("against")))
    return EXIT_OK


AGAINST_KEYS = ("jamming_learning_gh", "jamming_centroid_gh", "parallel_learning_gh", "auto_gh")


def earlier_poses(path: Path) -> list[dict]:
    """An earlier report's pose results (its planner.json); BadInput when it is not one."""
    try:
        poses = json.loads(path.read_text())["pose_results"]
        if not all(isinstance(p, dict) and {"object", "trial", "methods", "auto_gh"} <= p.keys() for p in poses):
            raise ValueError("a pose result lacks its object, trial, methods or auto_gh")
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise BadInput(f"--against {path}: not a planner report with pose results ({err})") from None
    return poses


def against(poses: list[dict], earlier: list[dict], path: Path) -> dict:
    """This run's Grasp-and-Hold beside an earlier report's on the same (object, pose index) pairs of the
    evaluation set: the earlier report's poses come from its own `pose_results`. The cells drop an object as the
    trial cell does at the pose's seed, so a pair is one pose: per method, the poses this run held and the earlier
    lost (won), the other way (lost), and those whose rectangle is the earlier's (the same plan)."""
    mine = {(p["object"], p["trial"]): p for p in poses}
    same = [p for p in earlier if (p["object"], p["trial"]) in mine and not p["object"].startswith("shape-")]
    pairs = [(mine[(p["object"], p["trial"])], p) for p in same]  # (this run's pose, the earlier one's)
    now, then = summary([a for a, _ in pairs]), summary(same)
    by_pose = {}
    for k in AGAINST_KEYS:
        m = k.removesuffix("_gh")
        by_pose[k] = {"won": sum(pose_outcome(a, m) and not pose_outcome(b, m) for a, b in pairs),
                      "lost": sum(pose_outcome(b, m) and not pose_outcome(a, m) for a, b in pairs),
                      "same_rect": None if m == "auto" else sum(_same_rect(a, b, m) for a, b in pairs)}
    return {"file": str(path), "poses": len(same), "this_run": {k: now[k] for k in AGAINST_KEYS},
            "earlier": {k: then[k] for k in AGAINST_KEYS}, "by_pose": by_pose}


def _same_rect(a: dict, b: dict, method: str) -> bool:
    """The two runs planned the same rectangle for the method (within a tenth of a pixel and a milliradian)."""
    ra, rb = a["methods"][method].get("rect"), b["methods"][method].get("rect")
    return ra is not None and rb is not None and bool(np.allclose(ra, rb, atol=1e-1, rtol=0.0))


def against_markdown(a: dict | None) -> str:
    if not a:
        return ""
    lines = [f"## Beside `{a['file']}` on the same {a['poses']} evaluation poses (object and pose index)\n",
             "| Grasp-and-Hold | this run | earlier | difference | held here, lost there | lost here, held there "
             "| same rectangle |", "|---|---|---|---|---|---|---|"]
    for k in AGAINST_KEYS:
        p = a.get("by_pose", {}).get(k, {})
        same = "-" if p.get("same_rect") is None else f"{p['same_rect']} of {a['poses']}"
        lines.append(f"| {k.removesuffix('_gh').replace('_', ', ')} | {a['this_run'][k]:.1f} % | {a['earlier'][k]:.1f} % "
                     f"| {a['this_run'][k] - a['earlier'][k]:+.1f} | {p.get('won', '-')} | {p.get('lost', '-')} | {same} |")
    return "\n".join(lines) + "\n\n"


def _resumed(kept: int, out: Path) -> str:
    """The report header's word on poses an earlier, interrupted run left: their time is not in this run's."""
    return f" (and {kept} poses kept from an earlier run in {out}/eval_runs.sqlite, their time not counted)" if kept else ""
