"""`gripcell eval planner`: the seed's Table I in the cell, the Cornell rectangle metric, planning time.

Per evaluation object, `trials` random poses (the object dropped from a seeded random orientation, as the grasp-trial
cell drops it at the pose's seed: the same poses as the reports made in that cell, so `--against` compares pose by
pose). Each method runs through the one loop (`app/run/loop.py`) as the seed's grasp-and-hold test, in a fresh cell
at the pose's seed:
the planner plans on that cell's own overhead frame, the state machine grasps once (no regrasp), lifts, and holds
the object lifted `hold_s` (the seed's 15 s); Grasp-and-Hold is the object still in the grip when the hold ends
(the judge's truth). The methods: the bed at the ranker's best rectangle and at the centroid (`planner.grasp_at:
centroid`), the jaws at theirs. `auto` is the gripper the loop's own choice over every gripper picks on the pose's
frame, with that gripper's outcome (the origami's side grasp runs once more when it is chosen); the always-* rows
are the learned rectangles of one gripper everywhere.

Pred is the seed's "prediction correctness" without a human: a jamming rectangle is correct when
its centre is on the object and it covers the object over at least half of the smaller of the two
areas; a parallel one when its centre is on the object and both plates, where they come down (5 mm
outside the rectangle's ends), land mostly (75 %) off it.

The seed's Table I leaves out (its dashes) the objects a gripper cannot grasp at all. Here a pose is
grippable by a gripper when one of its tried grasps (the learned one; for the bed also the centroid) held. The
G/H on the grippable poses is reported beside the G/H over all of them. (The reports made in the grasp-trial
cell, `reports/planner/planner.json`, also tried 10 random rectangles where none held; `grippable_probe`, which
`gripcell probe planner` runs on such a report, still does so in that cell.)
"""

from __future__ import annotations

import dataclasses
import sys
from dataclasses import dataclass

import cv2
import numpy as np

from app.campaign.engine import Engine, as_engine, run_jobs
from app.campaign.store import ResultStore
from app.planner.data import (
    CATEGORIES,
    GRIPPER_NAMES,
    TABLE_RGB,
    label_frame,
    object_category,
)
from app.run.pick_bench import press_settling
from app.run.scenario import Scenario, load_scenario, scenario_path
from controllers.grasp import Task
from perception.grasp.choice import GraspAt, NothingToGrasp, PlannerConfig
from sim_cell.interface import Approach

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
    """One random pose, tried through the one loop with each method: a fresh cell per method, the same pose (its seed),
    the loop planning on that cell's own overhead frame; the true mask and the object's box only judge."""
    from perception.grasp import planner
    from perception.grasp.choice import PlanOptions, plan
    from perception.grasp.weights import load_weights
    from sim_cell.grippers import gripper_specs

    judge = _Judge(job.object)
    rows, rects, confidence, top_score, plan_s, frame = {}, {}, {}, {}, [], None
    for method in METHODS:
        rows[method], seen = _try_method(job, method, judge)
        if not seen:
            continue
        frame = frame if frame is not None else seen["frame"]  # every method's cell shows the pose alike
        cand = seen["choice"].candidates[METHOD_GRIPPER[method]]
        rects[method] = cand.rect
        if method.endswith("_learning"):
            confidence[cand.gripper], top_score[cand.gripper] = cand.confidence, cand.score
            plan_s.append(seen["choice"].plan_s)
    scene = planner.prepare(frame, TABLE_RGB) if frame is not None else None  # the pose's mask and pixel size, once
    for method, rect in rects.items():
        rows[method]["pred"] = rect is not None and bool(
            prediction_correct(rect, METHOD_GRIPPER[method], judge.mask, planner.metres_per_px(scene)))
    # auto: what the loop's own choice over every gripper picks on this frame, with that gripper's outcome
    specs = gripper_specs()
    models = load_weights(tuple(n for n, sp in specs.items() if sp.approach is Approach.TOP))
    try:
        chosen = plan(frame, specs, models, PlanOptions(force_limit_n=float("inf"))).plan.gripper if frame else "jamming"
    except NothingToGrasp:
        chosen = "jamming"
    auto_gh = rows[f"{chosen}_learning"]["gh"] if chosen in GRIPPER_NAMES else _auto_other(job, chosen)
    grippable = {g: any(rows[m]["gh"] for m in METHODS if METHOD_GRIPPER[m] == g) for g in GRIPPER_NAMES}
    centroid_on = scene is not None and _centroid_on(scene.mask, judge.mask)
    return {"object": job.object, "trial": job.trial, "category": judge.category,
            "plan_s": float(np.median(plan_s)) if plan_s else 0.0, "chosen": chosen, "auto_gh": bool(auto_gh),
            "confidence": {g: confidence.get(g, 0.0) for g in GRIPPER_NAMES},
            "top_score": {g: top_score.get(g) for g in GRIPPER_NAMES}, "extent_m": judge.extent,
            **{f"{g}_grippable": bool(grippable[g]) for g in GRIPPER_NAMES},
            "centroid_on_object": bool(centroid_on), "methods": rows,
            # no method planned a grasp: a blank image for the report
            "rgb": frame.rgb if frame is not None else np.zeros((*judge.mask.shape, 3), np.uint8)}


class _Judge:
    """Called with each method's cell before its first frame; keeps, from the first, what judges the pose (truth):
    the object's true pixels in the overhead view, its category and its box."""

    def __init__(self, name: str) -> None:
        self.name = name
        self.mask: np.ndarray | None = None
        self.category, self.extent = "", [0.0, 0.0, 0.0]

    def __call__(self, cell) -> None:  # noqa: ANN001 - a SimCell; truth: the plan's judge and the report's category
        if self.mask is None:
            lo, hi = cell.object_aabb()
            self.mask, self.category = cell.true_overhead_mask(), object_category((lo, hi), self.name)
            self.extent = [float(v) for v in hi - lo]


def _try_method(job: EvalJob, method: str, judge: _Judge) -> tuple[dict, dict]:
    """One method's grasp-and-hold through the loop: its row (its "pred" judged by `evaluate_pose` on the pose's
    one scene), and the plan and frame it was made on ({} when the planner found no grasp: the pose counts as lost
    for the method)."""
    from app.run.loop import run_scenario  # here: the loop brings rerun, 0.5 s of every command's start

    gripper, seen = METHOD_GRIPPER[method], {}
    try:
        result = run_scenario(eval_scenario(job, method), "", None, before_plan=judge,
                              on_plan=lambda choice, frame: seen.update(choice=choice, frame=frame))
    except NothingToGrasp as err:
        return {"pred": False, "gh": False, "held_s": 0.0, "reason": str(err), "rect": None, "press_peak_n": None}, {}
    rect = seen["choice"].candidates[gripper].rect
    return {"pred": False, "gh": bool(result.held_lifted), "held_s": result.states.get("lift", 0.0),
            "reason": result.reason, "press_peak_n": result.press_peak_n, "target_force_n": result.target_force_n,
            "peak_force_true_n": result.peak_force_true_n, "force_limit_n": result.force_limit_n,
            "rect": None if rect is None else [rect.cx, rect.cy, rect.angle_rad, rect.width_px, rect.height_px]}, seen


def eval_scenario(job: EvalJob, method: str) -> Scenario:
    """The pick-top scenario for one pose and method as the seed's grasp-and-hold test: the object dropped at the
    pose's seed, one grasp (no regrasp), lifted and held `hold_s`."""
    base = load_scenario(scenario_path("pick-top"))
    cell = dataclasses.replace(base.cell, object=job.object, seed=POSE_SEED_BASE + job.trial, object_drop=True,
                               gripper=METHOD_GRIPPER.get(method, method))
    grasp = dataclasses.replace(base.grasp, attempts=1, hold_lifted_s=job.hold_s, task=Task.GRASP_HOLD)
    at = GraspAt.CENTROID if method == "jamming_centroid" else GraspAt.BEST
    return dataclasses.replace(base, name="eval-planner", cell=cell, grasp=grasp, planner=PlannerConfig(at),
                               max_sim_time_s=base.max_sim_time_s + job.hold_s)


def _auto_other(job: EvalJob, gripper: str) -> bool:
    """The choice took a gripper outside Table I's two (the origami's side grasp): its own run."""
    from app.run.loop import run_scenario

    return bool(run_scenario(eval_scenario(job, gripper), "", None).held_lifted)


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


def pose_outcome(pose: dict, method: str) -> bool:
    return bool(pose["auto_gh"]) if method == "auto" else bool(pose["methods"][method]["gh"])


# the pose-by-pose comparisons the summary reports: key -> (method a, method b, what the report calls it)
PAIRS = {"auto_vs_always_parallel": ("auto", "parallel_learning", "auto against always-parallel"),
         "auto_vs_always_jamming": ("auto", "jamming_learning", "auto against always-jamming"),
         "learning_vs_centroid": ("jamming_learning", "jamming_centroid", "jamming with learning against the centroid")}


def paired(poses: list[dict], a: str, b: str) -> dict:
    """Method a against b pose by pose (both were tried in every pose): the poses a held and b lost (won),
    the other way (lost), and the two-sided sign test's p on those (a margin the poses could give by chance)."""
    from scipy.stats import binomtest

    won = sum(pose_outcome(p, a) and not pose_outcome(p, b) for p in poses)
    lost = sum(pose_outcome(p, b) and not pose_outcome(p, a) for p in poses)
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
        "either_gh": _rate(urdf_poses, lambda r: pose_outcome(r, "jamming_learning") or pose_outcome(r, "parallel_learning")),
        "always_parallel_gh": t["parallel_learning"]["gh"],
        "jamming_learning_pred": t["jamming_learning"]["pred"], "jamming_centroid_pred": t["jamming_centroid"]["pred"],
        "parallel_learning_pred": t["parallel_learning"]["pred"],
        "plan_time_s": float(np.median(plan)) if plan else float("nan"),
        "plan_time_max_s": float(np.max(plan)) if plan else float("nan"),
        "poses": len(urdf_poses), "objects": len({p["object"] for p in urdf_poses}),
        "paired": {key: paired(urdf_poses, a, b) for key, (a, b, _) in PAIRS.items()},
        "closed_loop": closed_loop(urdf_poses),
    }


def closed_loop(poses: list[dict]) -> dict:
    """The rigid heads' force loops over the runs: the bed's presses against their target (`press_settling`), and
    the jaws' highest true grip force against the limit and how many runs went over it. Reports made before the
    runs kept these figures have none (their presses count 0)."""
    from sim_cell.grippers import gripper_specs

    bed = [p["methods"][m] for p in poses for m in METHODS if METHOD_GRIPPER[m] == "jamming"]
    jaws = [p["methods"][m] for p in poses for m in METHODS if METHOD_GRIPPER[m] == "parallel"
            if p["methods"][m].get("peak_force_true_n") is not None]
    drive_n = gripper_specs()["parallel"].pressure_max_pa  # the jaws' drive force: their limit where none is given
    limits = [min(r["force_limit_n"], drive_n) for r in jaws]
    return {"bed": press_settling(bed),
            "jaws_runs": len(jaws), "jaws_peak_true_n": max((r["peak_force_true_n"] for r in jaws), default=None),
            "jaws_limit_n": max(limits, default=None),
            "jaws_over_limit": sum(r["peak_force_true_n"] > lim for r, lim in zip(jaws, limits))}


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


def run_evaluation(objects: list[str], trials: int, hold_s: float, engine: Engine | int,
                   log=lambda s: print(s, file=sys.stderr), store: ResultStore | None = None) -> list[dict]:  # noqa: ANN001
    """Every pose of every object on the engine (or that many local processes), with progress; with a store,
    each pose is kept as it ends and the poses already there are not tried again."""
    jobs = [EvalJob(o, t, hold_s) for t in range(trials) for o in objects]  # every object's first pose first
    batch = run_jobs(evaluate_pose, jobs, as_engine(engine), describe_pose, log, store=store)
    batch.raise_failures(jobs, "poses")
    return batch.results


def describe_pose(p: dict) -> str:
    marks = " ".join(f"{m.split('_')[0][0]}{m.split('_')[1][0]}:{'ok' if p['methods'][m]['gh'] else '--'}"
                     for m in METHODS)
    return f"{p['object']} pose {p['trial']} ({p['category']}): {marks} auto={p['chosen']} plan {p['plan_s']:.2f} s"
