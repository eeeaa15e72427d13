"""`gripcell eval planner`: the seed's Table I in the cell, the Cornell rectangle metric, planning time.

Per evaluation object, `trials` random poses. In each pose the overhead frame is planned once for
both grippers; the cell then tries the jamming gripper at the learned rectangle and at the centroid,
and the parallel gripper at its learned rectangle, each held `hold_s` (the seed's 15 s). `auto`
is the gripper the calibrated choice picks in that pose, with that gripper's outcome; the
always-* rows are the learned rectangles of one gripper everywhere.

Pred is the seed's "prediction correctness" without a human: a jamming rectangle is correct when
its centre is on the object and it covers the object over at least half of the smaller of the two
areas; a parallel one when its centre is on the object and both plates, where they come down (5 mm
outside the rectangle's ends), land mostly (75 %) off it.

The seed's Table I leaves out (its dashes) the objects a gripper cannot grasp at all. Here a pose is
grippable by a gripper when one of its tried grasps (the learned one; for the bed also the centroid)
held, or else one of 10 random rectangles on the object holds for 2 s. The G/H on the grippable poses
is reported beside the G/H over all of them; the grippable share estimates, from below, what any
planner could reach with that gripper.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from app.errors import EXIT_OK, BadInput
from app.machine import machine
from app.planner_data import (
    CATEGORIES,
    CATEGORY_TITLES,
    GRIPPER_NAMES,
    TABLE_RGB,
    evaluation_objects,
    held_out_images,
    label_frame,
    object_category,
)
from app.pool import run_pool

METHODS = ("jamming_learning", "jamming_centroid", "parallel_learning")
METHOD_GRIPPER = {"jamming_learning": "jamming", "jamming_centroid": "jamming", "parallel_learning": "parallel"}
METHOD_TITLES = {"jamming_learning": "Jamming, learning", "jamming_centroid": "Jamming, centroid",
                 "parallel_learning": "Parallel, learning"}
POSE_SEED_BASE = 10_000  # evaluation poses never coincide with the label poses (seeds 0, 1)


@dataclass(frozen=True)
class EvalJob:
    object: str
    trial: int
    hold_s: float


def _rect_mask(rect, shape: tuple[int, int]) -> np.ndarray:  # noqa: ANN001 - a GraspRect
    mask = np.zeros(shape, np.uint8)
    cv2.fillConvexPoly(mask, np.round(rect.corners()).astype(np.int32), 1)
    return mask.astype(bool)


def prediction_correct(rect, gripper: str, true_mask: np.ndarray, metres_per_px: float) -> bool:  # noqa: ANN001
    """The cell's stand-in for the seed's human check of a predicted rectangle (see the module's docstring)."""
    from perception.grasp.rect import GraspRect
    from sim_cell.grippers.parallel import ParallelJawDesign

    h, w = true_mask.shape
    col, row = int(np.clip(round(rect.cx), 0, w - 1)), int(np.clip(round(rect.cy), 0, h - 1))
    if not true_mask[row, col]:
        return False
    if gripper == "jamming":
        area = _rect_mask(rect, true_mask.shape)
        return (area & true_mask).sum() >= 0.5 * min(area.sum(), true_mask.sum())
    # the plates come down 5 mm outside the rectangle's ends (the jaws open to its width + 1 cm)
    thick, wide, _ = ParallelJawDesign().jaw_size_m
    c, s = np.cos(rect.angle_rad), np.sin(rect.angle_rad)
    for sign in (-1.0, 1.0):
        offset = sign * (rect.width_px / 2 + (0.005 + thick / 2) / metres_per_px)
        plate = GraspRect(rect.cx + offset * c, rect.cy + offset * s, rect.angle_rad, thick / metres_per_px,
                          wide / metres_per_px)
        pm = _rect_mask(plate, true_mask.shape)
        if pm.sum() and (pm & true_mask).sum() > 0.25 * pm.sum():
            return False
    return True


def evaluate_pose(job: EvalJob) -> dict:
    """Plan one random pose for both grippers and try the three methods in the cell."""
    from perception.grasp import planner
    from perception.grasp.weights import load_weights
    from sim_cell.grasp_trial import GraspTrialCell, TrialConfig

    models = load_weights(GRIPPER_NAMES)
    with GraspTrialCell(TrialConfig(object=job.object, seed=POSE_SEED_BASE + job.trial, hold_s=job.hold_s)) as cell:
        frame, true_mask = cell.overhead(with_mask=True)
        category, extent = object_category(cell, job.object), np.subtract(*cell.aabb()[::-1])  # at rest, before any trial
        start = time.perf_counter()
        scene = planner.prepare(frame, TABLE_RGB)
        ranked = {g: planner.rank(scene, g, models[g]) for g in GRIPPER_NAMES}
        plan_s = time.perf_counter() - start
        chosen = planner.choose(list(ranked.values())).gripper if scene.mask.any() else "jamming"
        picks = {"jamming_learning": ranked["jamming"].rects[:1],
                 "jamming_centroid": [r for r in [planner.centroid_rect(scene.mask, "jamming")] if r],
                 "parallel_learning": ranked["parallel"].rects[:1]}
        rows = {}
        for method, rects in picks.items():
            gripper = METHOD_GRIPPER[method]
            if not rects:
                rows[method] = {"pred": False, "gh": False, "held_s": 0.0, "rect": None}
                continue
            out = cell.try_grasp(gripper, planner.to_grasp(scene, rects[0], gripper))
            r = rects[0]
            rows[method] = {"pred": bool(prediction_correct(r, gripper, true_mask, planner.metres_per_px(scene))),
                            "gh": bool(out.held),
                            "held_s": out.held_s, "rect": [r.cx, r.cy, r.angle_rad, r.width_px, r.height_px]}
        grippable = {g: any(rows[m]["gh"] for m in METHODS if METHOD_GRIPPER[m] == g)
                     or grippable_probe(cell, scene, g, job.trial) for g in GRIPPER_NAMES}
        return {"object": job.object, "trial": job.trial, "category": category,
                "plan_s": plan_s, "chosen": chosen, "auto_gh": rows[f"{chosen}_learning"]["gh"],
                "confidence": {g: ranked[g].confidence for g in GRIPPER_NAMES},
                "top_score": {g: float(ranked[g].scores[0]) if ranked[g].rects else None for g in GRIPPER_NAMES},
                "extent_m": [float(v) for v in extent],
                **{f"{g}_grippable": bool(grippable[g]) for g in GRIPPER_NAMES},
                "centroid_on_object": bool(_centroid_on(scene.mask, true_mask)), "methods": rows,
                "rgb": frame.rgb}


def _centroid_on(mask: np.ndarray, true_mask: np.ndarray) -> bool:
    ys, xs = np.nonzero(mask)
    return bool(len(xs)) and bool(true_mask[int(round(ys.mean())), int(round(xs.mean()))])


GRIPPABLE_RECTS = 10  # random rectangles the evaluation tries on a pose where no planned grasp held
GRIPPABLE_HOLD_S = 2.0  # (s)


def grippable_probe(cell, scene, gripper: str, trial: int, first: int = 0, count: int = GRIPPABLE_RECTS) -> bool:  # noqa: ANN001
    """One of `count` random rectangles on the object holds for 2 s: the pose's rectangles in a fixed random
    order (by its trial), from the `first`; `gripcell probe planner` goes on where the evaluation stopped."""
    from perception.grasp import planner

    rng = np.random.default_rng(trial + 77)
    cands = planner.candidates(scene.mask, gripper)
    for i in rng.permutation(len(cands))[first:first + count]:
        if cell.try_grasp(gripper, planner.to_grasp(scene, cands[i], gripper), hold_s=GRIPPABLE_HOLD_S).held:
            return True
    return False


def grippable_share(entry: dict, gripper: str) -> float:
    """The share (%) of a Table I entry's poses that `gripper` can grip."""
    return 100.0 * entry[f"{gripper}_grippable_poses"] / entry["poses"]


def pose_records(poses: list[dict]) -> list[dict]:
    """Pose results as a report keeps them: everything but the overhead image."""
    return [{k: v for k, v in p.items() if k != "rgb"} for p in poses]


def _rate(rows: list[dict], key) -> float:  # noqa: ANN001
    return 100.0 * float(np.mean([key(r) for r in rows])) if rows else float("nan")


def aggregate(poses: list[dict]) -> dict:
    """Table I by category, and the summary percentages."""
    table = {}
    for cat in (*CATEGORIES, "all"):
        rows = [p for p in poses if cat == "all" or p["category"] == cat]
        entry = {"poses": len(rows), "objects": len({p["object"] for p in rows})}
        for g in GRIPPER_NAMES:
            entry[f"{g}_grippable_poses"] = sum(r[f"{g}_grippable"] for r in rows)
        for m in METHODS:
            grip = [r for r in rows if r[f"{METHOD_GRIPPER[m]}_grippable"]]
            entry[m] = {"pred": _rate(rows, lambda r, m=m: r["methods"][m]["pred"]),
                        "gh": _rate(rows, lambda r, m=m: r["methods"][m]["gh"]),
                        "gh_grippable": _rate(grip, lambda r, m=m: r["methods"][m]["gh"])}
        entry["auto_gh"] = _rate(rows, lambda r: r["auto_gh"])
        table[cat] = entry
    return table


def _outcome(pose: dict, method: str) -> bool:
    return bool(pose["auto_gh"]) if method == "auto" else bool(pose["methods"][method]["gh"])


# the pose-by-pose comparisons the summary reports: key -> (method a, method b, what the report calls it)
PAIRS = {"auto_vs_always_parallel": ("auto", "parallel_learning", "auto against always-parallel"),
         "auto_vs_always_jamming": ("auto", "jamming_learning", "auto against always-jamming"),
         "learning_vs_centroid": ("jamming_learning", "jamming_centroid", "jamming with learning against the centroid")}


def paired(poses: list[dict], a: str, b: str) -> dict:
    """Method a against b pose by pose (both were tried in every pose): the poses a held and b lost (won),
    the other way (lost), and the two-sided sign test's p on those (a margin the poses could give by chance)."""
    from scipy.stats import binomtest

    won = sum(_outcome(p, a) and not _outcome(p, b) for p in poses)
    lost = sum(_outcome(p, b) and not _outcome(p, a) for p in poses)
    return {"won": won, "lost": lost, "sign_test_p": float(binomtest(won, won + lost).pvalue) if won + lost else 1.0}


def summary(urdf_poses: list[dict]) -> dict:
    """The keys the issue asks for, over the evaluation set (random_urdfs 500 to 699)."""
    t = aggregate(urdf_poses)["all"]
    plan = [p["plan_s"] for p in urdf_poses]
    return {
        "jamming_learning_gh": t["jamming_learning"]["gh"], "jamming_centroid_gh": t["jamming_centroid"]["gh"],
        "parallel_learning_gh": t["parallel_learning"]["gh"],
        "parallel_learning_gh_grippable": t["parallel_learning"]["gh_grippable"],
        "jamming_learning_gh_grippable": t["jamming_learning"]["gh_grippable"],
        "jamming_centroid_gh_grippable": t["jamming_centroid"]["gh_grippable"],
        **{f"{g}_grippable": _rate(urdf_poses, lambda r, g=g: r[f"{g}_grippable"]) for g in GRIPPER_NAMES},
        "auto_gh": t["auto_gh"], "always_jamming_gh": t["jamming_learning"]["gh"],
        # the choice's ceiling: the poses where either gripper's learned pick held
        "either_gh": _rate(urdf_poses, lambda r: _outcome(r, "jamming_learning") or _outcome(r, "parallel_learning")),
        "always_parallel_gh": t["parallel_learning"]["gh"],
        "jamming_learning_pred": t["jamming_learning"]["pred"], "jamming_centroid_pred": t["jamming_centroid"]["pred"],
        "parallel_learning_pred": t["parallel_learning"]["pred"],
        "plan_time_s": float(np.median(plan)) if plan else float("nan"),
        "plan_time_max_s": float(np.max(plan)) if plan else float("nan"),
        "poses": len(urdf_poses), "objects": len({p["object"] for p in urdf_poses}),
        "paired": {key: paired(urdf_poses, a, b) for key, (a, b, _) in PAIRS.items()},
    }


def category_margins(table: dict) -> dict:
    """The seed's way of comparing methods (Table I, "an average increase of 18 %"): the mean over the
    categories present of each category's Grasp-and-Hold difference, every category weighing the same.

    `*_grippable` keys: the same on the poses the bed can grip, a category left out where it grips none
    (the seed's dashes)."""
    cats = [c for c in CATEGORIES if table[c]["poses"]]
    gh = {c: {m: table[c][m]["gh"] for m in METHODS} | {"auto": table[c]["auto_gh"]} for c in cats}
    grip_cats = [c for c in cats if table[c]["jamming_grippable_poses"]]

    def margin(a: str, b: str) -> float:
        return float(np.mean([gh[c][a] - gh[c][b] for c in cats])) if cats else float("nan")

    def grip_margin(a: str, b: str) -> float:
        diffs = [table[c][a]["gh_grippable"] - table[c][b]["gh_grippable"] for c in grip_cats]
        return float(np.mean(diffs)) if diffs else float("nan")

    def ceiling() -> float:  # the bed's grippable share, where any planner's G/H could reach, minus the centroid's
        diffs = [grippable_share(table[c], "jamming") - gh[c]["jamming_centroid"] for c in cats]
        return float(np.mean(diffs)) if diffs else float("nan")

    return {"categories": cats,
            "jamming_learning_minus_centroid": margin("jamming_learning", "jamming_centroid"),
            "jamming_ceiling_minus_centroid": ceiling(),
            "auto_minus_always_jamming": margin("auto", "jamming_learning"),
            "auto_minus_always_parallel": margin("auto", "parallel_learning"),
            "grippable_categories": grip_cats,
            "jamming_learning_minus_centroid_grippable": grip_margin("jamming_learning", "jamming_centroid"),
            "per_category": {c: gh[c] | {"poses": table[c]["poses"],
                                         "jamming_grippable_poses": table[c]["jamming_grippable_poses"]}
                             for c in cats}}


def rectangle_accuracy(images: list[dict], models: dict) -> dict:
    """The Cornell metric on held-out label images: each gripper's top rectangle against the image's held ones.

    Per gripper the accuracy (%) over the images that have a held rectangle for it; `mean` over the grippers."""
    from perception.grasp import planner
    from perception.grasp.rect import GraspRect, cornell_match

    hits: dict[str, list[bool]] = {name: [] for name in GRIPPER_NAMES}
    for d in images:
        scene = planner.prepare(label_frame(d), TABLE_RGB)
        for g, name in enumerate(GRIPPER_NAMES):
            rows = (d["gripper"] == g) & (d["tried"] == 1) & (d["held"] == 1)
            if rows.any():
                top = planner.rank(scene, name, models[name], top=1).rects
                hits[name].append(bool(top) and cornell_match(top[0], [GraspRect(*r) for r in d["rects"][rows]]))
    out = {name: {"accuracy": 100.0 * float(np.mean(h)) if h else float("nan"), "images": len(h)}
           for name, h in hits.items()}
    valid = [v["accuracy"] for v in out.values() if np.isfinite(v["accuracy"])]
    out["mean"] = float(np.mean(valid)) if valid else float("nan")
    return out


def run_evaluation(objects: list[str], trials: int, hold_s: float, workers: int,
                   log=lambda s: print(s, file=sys.stderr)) -> list[dict]:  # noqa: ANN001
    """Every pose of every object on `workers` processes, with progress."""
    return run_pool(evaluate_pose, [EvalJob(o, t, hold_s) for o in objects for t in range(trials)], workers,
                    describe_pose, log)


def describe_pose(p: dict) -> str:
    marks = " ".join(f"{m.split('_')[0][0]}{m.split('_')[1][0]}:{'ok' if p['methods'][m]['gh'] else '--'}"
                     for m in METHODS)
    return f"{p['object']} pose {p['trial']} ({p['category']}): {marks} auto={p['chosen']} plan {p['plan_s']:.2f} s"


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
    from app.recorder import save_planner_report
    from perception.grasp.weights import PlannerWeightsError, load_weights

    out = args.out if args.out != Path("reports/force") else Path("reports/planner")
    if args.objects < 0 or args.trials < 1 or args.hold_s <= 0 or args.workers < 1:
        raise BadInput("--objects must be at least 0, --trials and --workers at least 1, --hold-s positive")
    try:
        load_weights(GRIPPER_NAMES)
    except PlannerWeightsError as err:
        raise BadInput(str(err)) from None
    objects = [o for o in evaluation_objects(args.objects) if not (args.no_shapes and o.startswith("shape-"))]
    if not objects:
        raise BadInput("nothing to evaluate: --objects 0 with --no-shapes")
    held_out = held_out_images(args.labels)  # a bad set fails before the long part, not after
    start = time.perf_counter()
    poses = run_evaluation(objects, args.trials, args.hold_s, args.workers)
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
                   "machine": machine()})
    out.mkdir(parents=True, exist_ok=True)
    urdf_table, shape_table = aggregate(urdf), aggregate(shapes)
    report = (f"# gripcell eval planner --objects {args.objects} --trials {args.trials} --hold-s {args.hold_s:g}\n\n"
              f"{machine()}, {result['wall_s']:.0f} s\n\n## Evaluation set: random_urdfs 500-699 "
              f"({result['objects']} objects, {result['poses']} poses)\n\n{table_markdown(urdf_table)}\n\n"
              f"## The cell's evaluation shapes (sizes never trained on)\n\n{table_markdown(shape_table)}\n\n"
              f"{per_object_markdown(shapes)}\n\n## Both together, by category (the seed's comparison)\n\n"
              f"{table_markdown(combined_table)}\n\n{margins_markdown(result['by_category'])}\n\n"
              f"{paired_markdown(result['paired'])}\n\n"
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
    return EXIT_OK
