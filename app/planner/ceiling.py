"""`gripcell probe planner`: how far any planner could go on the evaluation's poses.

`eval planner` calls a pose grippable by a gripper when one of its planned grasps held, or one of 10
random rectangles on the object held for 2 s; the share of grippable poses bounds, from below, the
Grasp-and-Hold a perfect planner would reach. A bound from 10 tries may be loose, so this command
takes an evaluation report, goes back to each pose it found ungrippable (the cell is deterministic:
the same object, pose seed and overhead image), and tries `--rects` more random rectangles, the next
ones in the same order. It reports the grippable shares again, and the seed's category-averaged margin
that a planner holding every grippable pose would reach over the centroid (Table I's "18 %").
Nothing is tuned: the rankers are not used.
"""

from __future__ import annotations

import argparse
import copy
import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from app.campaign.commands import engine_from
from app.campaign.engine import run_pool
from app.errors import EXIT_OK, BadInput
from app.machine import machine
from app.planner.data import CATEGORY_TITLES, GRIPPER_NAMES, TABLE_RGB
from app.planner.evaluation import (
    GRIPPABLE_RECTS,
    POSE_SEED_BASE,
    aggregate,
    category_margins,
    grippable_probe,
    grippable_share,
)
from app.verbs import add_engine_arguments, int_in


@dataclass(frozen=True)
class ProbeJob:
    object: str
    trial: int
    gripper: str
    rects: int


def probe_pose(job: ProbeJob) -> dict:
    """Try `rects` more random rectangles of one gripper on one evaluation pose (2 s holds)."""
    from perception.grasp import planner
    from sim_cell.grasp_trial import GraspTrialCell, TrialConfig

    with GraspTrialCell(TrialConfig(object=job.object, seed=POSE_SEED_BASE + job.trial)) as cell:
        frame, _ = cell.overhead()
        scene = planner.prepare(frame, TABLE_RGB)
        held = bool(scene.mask.any()) and grippable_probe(cell, scene, job.gripper, job.trial, GRIPPABLE_RECTS,
                                                          job.rects)
    return {"object": job.object, "trial": job.trial, "gripper": job.gripper, "grippable": held}


def _describe(r: dict) -> str:
    return f"{r['object']} pose {r['trial']} {r['gripper']}: {'a rectangle held' if r['grippable'] else 'none held'}"


def load_poses(path: Path) -> list[dict]:
    """The pose results of an `eval planner` report (planner.json); BadInput if it is not one."""
    try:
        report = json.loads(path.read_text())
        poses = report["pose_results"]
        for p in poses:
            p["object"], int(p["trial"]), p["category"], p["methods"]["jamming_centroid"]["gh"]
            for g in GRIPPER_NAMES:
                bool(p[f"{g}_grippable"])
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise BadInput(f"--report {path}: not an eval planner report with pose results ({err!r})") from None
    if not poses:
        raise BadInput(f"--report {path}: no poses")
    if report.get("through") == "loop":
        raise BadInput(f"--report {path}: its poses ran through the one loop; the probe tries rectangles in the "
                       "grasp-trial cell, whose poses are not these (give it a report made there, "
                       "reports/planner/planner.json)")
    return poses


def probed(poses: list[dict], results: list[dict]) -> list[dict]:
    """The poses with the grippable flags the probe found (a pose only ever turns grippable)."""
    found = {(r["object"], r["trial"], r["gripper"]) for r in results if r["grippable"]}
    out = copy.deepcopy(poses)
    for p in out:
        for g in GRIPPER_NAMES:
            p[f"{g}_grippable"] = bool(p[f"{g}_grippable"]) or (p["object"], p["trial"], g) in found
    return out


def ceiling_summary(before: list[dict], after: list[dict]) -> dict:
    """Per category and over all poses: the bed's and the jaws' grippable shares and the margin ceiling."""
    tables = {"before": aggregate(before), "after": aggregate(after)}
    margins = {k: category_margins(t) for k, t in tables.items()}
    cats = margins["after"]["categories"]
    return {
        "per_category": {c: {"poses": tables["after"][c]["poses"],
                             "jamming_centroid_gh": tables["after"][c]["jamming_centroid"]["gh"],
                             "jamming_learning_gh": tables["after"][c]["jamming_learning"]["gh"],
                             **{f"{g}_grippable_{k}": grippable_share(tables[k][c], g)
                                for g in GRIPPER_NAMES for k in tables}} for c in cats},
        "categories": cats,
        "jamming_learning_minus_centroid": margins["after"]["jamming_learning_minus_centroid"],
        "ceiling_minus_centroid_before": margins["before"]["jamming_ceiling_minus_centroid"],
        "ceiling_minus_centroid_after": margins["after"]["jamming_ceiling_minus_centroid"],
    }


def ceiling_markdown(s: dict, command: str) -> str:
    lines = [f"# {command}", "", f"{s['machine']}, {s['wall_s']:.0f} s; {s['probed']['jamming']} bed poses and "
             f"{s['probed']['parallel']} jaw poses probed, {s['turned']['jamming']} and {s['turned']['parallel']} "
             "turned grippable", "",
             "| category | poses | bed grippable % (eval) | bed grippable % (probed) | centroid G/H % | "
             "learning G/H % | jaws grippable % (probed) |", "|---|---|---|---|---|---|---|"]
    for c in s["categories"]:
        e = s["per_category"][c]
        lines.append(f"| {CATEGORY_TITLES.get(c, c)} | {e['poses']} | {e['jamming_grippable_before']:.1f} | "
                     f"{e['jamming_grippable_after']:.1f} | {e['jamming_centroid_gh']:.1f} | "
                     f"{e['jamming_learning_gh']:.1f} | {e['parallel_grippable_after']:.1f} |")
    lines += ["", f"Averaged over the {len(s['categories'])} categories: jamming with learning minus the centroid "
              f"{s['jamming_learning_minus_centroid']:+.1f} points; a planner holding every grippable pose would reach "
              f"{s['ceiling_minus_centroid_before']:+.1f} by the evaluation's probe and "
              f"{s['ceiling_minus_centroid_after']:+.1f} by this one."]
    return "\n".join(lines) + "\n"


def ceiling_command(args: argparse.Namespace) -> int:
    """`gripcell probe planner --report planner.json [--rects N]`: the grippable shares with more tries."""
    poses = load_poses(args.report)
    jobs = [ProbeJob(p["object"], int(p["trial"]), g, args.rects) for p in poses for g in GRIPPER_NAMES
            if not p[f"{g}_grippable"]]
    print(f"{len(jobs)} ungrippable (pose, gripper) pairs in {args.report}: {args.rects} more rectangles each",
          file=sys.stderr)
    start = time.perf_counter()
    results = run_pool(probe_pose, jobs, engine_from(args), _describe) if jobs else []
    after = probed(poses, results)
    s = ceiling_summary(poses, after)
    s.update({"report": str(args.report), "rects": args.rects, "rects_in_eval": GRIPPABLE_RECTS,
              "probed": {g: sum(j.gripper == g for j in jobs) for g in GRIPPER_NAMES},
              "turned": {g: sum(r["grippable"] and r["gripper"] == g for r in results) for g in GRIPPER_NAMES},
              "wall_s": time.perf_counter() - start, "machine": machine(), "results": results})
    command = f"gripcell probe planner --report {args.report} --rects {args.rects}"
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "ceiling.json").write_text(json.dumps(s, indent=1))
    text = ceiling_markdown(s, command)
    (args.out / "ceiling.md").write_text(text)
    print(json.dumps({k: v for k, v in s.items() if k != "results"}) if args.json else text)
    return EXIT_OK


def add_probe_command(sub: argparse._SubParsersAction) -> None:
    """`gripcell probe planner --report R [--rects N] [--workers W] [--out DIR] [--json]`, `gripcell probe flat`."""
    from app.planner.flat_probe import add_flat_options

    pr = sub.add_parser("probe", help="experiments on the cell: planner (more random grasps on the poses an evaluation "
                                      "found ungrippable: what any planner could reach), flat (the flat-plate sweep)")
    pr.add_argument("what", choices=["planner", "flat"])
    pr.add_argument("--report", type=Path, default=Path("reports/planner/planner.json"),
                    help="planner: an eval planner report (planner.json)")
    pr.add_argument("--rects", type=int_in(1, 1000), default=20, help="planner: more random rectangles per ungrippable pose "
                    "(2 s holds)")
    add_engine_arguments(pr)
    pr.add_argument("--out", type=Path, default=Path("reports/planner"), help="where ceiling.{json,md} or "
                    "flat.{json,md,png} go")
    pr.add_argument("--json", action="store_true")
    add_flat_options(pr)
