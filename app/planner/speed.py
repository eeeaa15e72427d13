"""`gripcell bench planner`: the planner's time per overhead image, and its ranking against the shipped reference.

On the held-out label images that ship with the rankers, `plan` scores both top-down heads (features, mask and the
rectangle search) as the loop does; each image's time and each head's best rectangles, in order, with their scores.
The reference (`perception/grasp/weights/held_out_top.json`) holds what the planner ranked there when it was written
(`gripcell bench planner --save-reference`): a faster planner must pick the same top rectangle for every head on every
image, with the same score. Deeper down the ranking (the jaws keep 12 or 48), a rectangle that differs is reported:
the best rectangles are spread 4 px apart, and two neighbours 3 px apart can tie: the cells their 3 x 3 neighbourhoods
do not share all off the object, each counted as the lowest score. Which of them is kept turns on the sort's tie
order and the last bit of a sum of the same nine numbers in another order (measured on the two such rankings of the
38 images: the same to 1e-16).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from app.errors import EXIT_FAILED, EXIT_OK, BadInput
from app.machine import machine
from app.planner.data import GRIPPER_NAMES, held_out_images, label_frame

SCORE_ATOL = 1e-5  # scores may differ in their last bits where a change sums in another order (the maps are
# float32); the rectangles may not


def reference_path() -> Path:
    from perception.grasp.weights import WEIGHTS_DIR

    return WEIGHTS_DIR / "held_out_top.json"


def rank_images(images: list[dict]) -> list[dict]:
    """Each image planned for both top-down heads: its time (s) and each head's ranked rectangles with scores."""
    from perception.grasp.choice import PlanOptions, plan
    from perception.grasp.weights import load_weights
    from sim_cell.grippers import gripper_specs

    specs = {n: s for n, s in gripper_specs().items() if n in GRIPPER_NAMES}
    models = load_weights(GRIPPER_NAMES)
    out = []
    for d in images:
        choice = plan(label_frame(d), specs, models, PlanOptions())
        out.append({"object": str(d["object"]), "seed": int(d["seed"]), "plan_s": choice.plan_s,
                    "top": {n: [[r.cx, r.cy, r.angle_rad, r.width_px, r.height_px, float(s)]
                                for r, s in choice.candidates[n].rects] for n in specs}})
    return out


def differences(ranked: list[dict], reference: list[dict], deeper: bool = True) -> list[str]:
    """Where the ranking is not the reference's: a rectangle or its order changed, or a score moved; deeper False:
    the top rectangle of each head alone."""
    if len(ranked) != len(reference):
        return [f"{len(ranked)} images against the reference's {len(reference)}"]
    out = []
    for i, (a, b) in enumerate(zip(ranked, reference)):
        for name in b["top"]:
            mine, theirs = np.array(a["top"].get(name, [])), np.array(b["top"][name])
            if not deeper:
                mine, theirs = mine[:1], theirs[:1]
            where = f"image {i} ({b['object']}), {name}"
            if mine.shape != theirs.shape:
                out.append(f"{where}: {len(mine)} rectangles against {len(theirs)}")
            elif not np.array_equal(mine[:, :5], theirs[:, :5]):
                k = int(np.argmax(np.any(mine[:, :5] != theirs[:, :5], axis=1)))
                out.append(f"{where}: rectangle {k} is {mine[k, :5].tolist()}, the reference's {theirs[k, :5].tolist()}")
            elif not np.allclose(mine[:, 5], theirs[:, 5], rtol=0.0, atol=SCORE_ATOL):
                out.append(f"{where}: scores differ by up to {np.abs(mine[:, 5] - theirs[:, 5]).max():.3g}")
    return out


def add_bench_planner_arguments(bench: argparse.ArgumentParser) -> None:
    bench.add_argument("--save-reference", action="store_true", help="planner: write this ranking as the reference "
                       "(once, on the planner whose ranking is the reference)")


def bench_planner_command(args: argparse.Namespace) -> int:
    """`gripcell bench planner [--json]`: time per image (median, slowest) and the ranking against the reference."""
    images = held_out_images(None)
    ranked = rank_images(images)
    times = np.array([r["plan_s"] for r in ranked])
    path = reference_path()
    if args.save_reference:
        path.write_text(json.dumps([{k: r[k] for k in ("object", "seed", "top")} for r in ranked]) + "\n")
        top: list[str] = []
        deeper: list[str] = []
    else:
        try:
            reference = json.loads(path.read_text())
        except (OSError, ValueError) as err:
            raise BadInput(f"{path}: no readable reference ranking ({err})") from None
        top = differences(ranked, reference, deeper=False)
        deeper = [d for d in differences(ranked, reference) if d not in top]
    report = {"images": len(ranked), "plan_s_median": float(np.median(times)), "plan_s_max": float(times.max()),
              "same_top": not top, "top_differences": top, "deeper_differences": deeper, "machine": machine()}
    if args.json:
        print(json.dumps(report))
    else:
        print(f"planning (features, mask and search for {' and '.join(GRIPPER_NAMES)}) on {len(ranked)} held-out "
              f"images: median {report['plan_s_median']:.3f} s, slowest {report['plan_s_max']:.3f} s, on {machine()}")
        heads = sum(len(r["top"]) for r in ranked)
        print("top rectangles: " + ("written as the reference" if args.save_reference else
                                    f"the reference's in all {heads} rankings" if not top else
                                    f"{len(top)} of {heads} differ from the reference's"))
        if not args.save_reference:
            print(f"deeper down: {len(deeper)} rankings differ from the reference's" if deeper else
                  "deeper down: the reference's, rectangle for rectangle")
        for line in (top + deeper)[:10]:
            print("  " + line, file=sys.stderr)
    return EXIT_OK if not top else EXIT_FAILED
