"""`gripcell bench pick`: the one loop's pick and place with the planner's choice, over objects it was never tuned on.

Objects: the planner's evaluation set (random_urdfs 500 to 699, evenly spread), pybullet_data objects in
neither the training nor the evaluation set (`--outside`), and `--fresh N` of random_urdfs 700 to 999, which no
training, evaluation or tuning of this project has used: the honest test of what the loop does on objects
nobody looked at. Each object is tried in several poses (a seeded yaw and placement). Every run is
`gripcell run pick-top --gripper auto` (or the scenario given): success means placed within tolerance,
resting, unbroken, the true force within the limit. Each run's result is a file under the report's `runs/`
as soon as it ends, so an interrupted bench resumes where it stopped with `--resume` (without it, it starts afresh).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

import numpy as np

from app.campaign.commands import engine_from
from app.campaign.engine import run_pool
from app.errors import EXIT_OK, BadInput
from app.machine import machine
from app.run.scenario import Scenario
from app.verbs import int_in
from perception.force.errors import WeightsError

OUTSIDE = ("objects/mug.urdf", "duck_vhacd.urdf", "teddy_vhacd.urdf", "cube_small.urdf", "sphere_small.urdf",
           "lego/lego.urdf", "jenga/jenga.urdf", "domino/domino.urdf", "soccerball.urdf", "block.urdf")
FRESH_URDFS = range(700, 1000)  # random_urdfs outside the training (000-499) and evaluation (500-699) sets
KEYS = ("outcome", "reason", "gripper", "confidence", "broken", "dropped", "placed_error_m", "peak_force_true_n",
        "force_limit_n", "sim_time_s", "real_time_factor", "slips", "press_peak_n", "press_true_n", "target_force_n", "attempts",
        "regrasps")
PRESS_TOLERANCE = 0.15  # the bed's press settles within this fraction of its target, as its estimate reads it ...
TRUE_PRESS_TOLERANCE = 0.20  # ... and pushes within this fraction of it as it jams, by the wrist sensor whatever the
# loop estimated the press from (issue 19's bound)


@dataclasses.dataclass(frozen=True)
class PickJob:
    """One pick: an object in one pose, by a scenario."""

    object: str
    pose: int  # seeds the yaw and the placement
    scenario: str  # a built-in scenario or a file
    gripper: str
    set: str  # "evaluation", "outside", "fresh" or "train"
    force_source: str | None = None  # the scenario's own unless given (a head runs its own where it does not serve it)

    @property
    def key(self) -> str:
        return f"{self.object.replace('/', '_')}-p{self.pose}-{self.gripper}" + (
            f"-{self.force_source}" if self.force_source else "")


def fresh_objects(count: int, urdfs: range = FRESH_URDFS) -> list[str]:
    """`count` random_urdfs spread evenly over `urdfs` (700 to 999 unless given)."""
    if count <= 0:
        return []
    ids = np.linspace(urdfs.start, urdfs.stop - 1, min(count, len(urdfs))).round().astype(int)
    return [f"random_urdfs/{i:03d}/{i:03d}.urdf" for i in dict.fromkeys(ids)]


def dropped_pose(base: Scenario, obj: str, seed: int, gripper: str) -> Scenario:
    """`base` with `obj` dropped to rest in the pose `seed` gives (a seeded yaw and placement) and `gripper` on the
    arm: a random resting pose, as the planner's evaluation has them."""
    yaw = float(np.random.default_rng(seed).uniform(-np.pi, np.pi))
    return dataclasses.replace(base, cell=dataclasses.replace(base.cell, object=obj, seed=seed, object_yaw_rad=yaw,
                                                              gripper=gripper, object_drop=True))


def category(half_extents_m: tuple[float, float, float]) -> str:
    """The seed's Table I category from the resting extents (as `app.planner.data.object_category`)."""
    ext = 2 * np.asarray(half_extents_m) - 0.002
    if ext[2] < 0.012:
        return "flat"
    if ext[2] > 1.3 * min(ext[0], ext[1]):
        return "unstable"
    return "small" if max(ext[0], ext[1]) <= 0.0765 else "big"


def _one(job: PickJob) -> dict:
    """One pick in a fresh cell (in a worker process)."""
    from app.run.loop import run_scenario
    from app.run.scenario import load_scenario, scenario_path
    from perception.grasp.choice import NothingToGrasp

    scenario = dropped_pose(load_scenario(scenario_path(job.scenario)), job.object, job.pose, job.gripper)
    if job.force_source is not None:
        scenario = dataclasses.replace(scenario, force_source=job.force_source)
    extents: dict = {}
    row = {"object": job.object, "pose": job.pose, "set": job.set, "yaw_rad": scenario.cell.object_yaw_rad}
    try:
        result = run_scenario(scenario, "", None,
                              before_plan=lambda c: extents.update(half=c.object.half_extents_m))  # truth: the category
        row |= {k: result.to_json()[k] for k in KEYS}
    except NothingToGrasp as err:
        row |= {"outcome": "failure", "reason": str(err), "gripper": "none", "confidence": {}, "broken": False,
                "dropped": False, "placed_error_m": None, "peak_force_true_n": 0.0, "force_limit_n": None,
                "sim_time_s": 0.0, "real_time_factor": 0.0, "slips": 0, "press_peak_n": None, "press_true_n": None,
                "target_force_n": None,
                "attempts": 0, "regrasps": []}
    row["category"] = category(extents["half"]) if "half" in extents else "?"
    return row


def summary(runs: list[dict]) -> dict:
    """Success by set, by category and by gripper; breaks, drops, limit exceedances and the failure reasons."""
    def rate(rs: list[dict]) -> dict:
        return {"runs": len(rs), "success": float(np.mean([r["outcome"] == "success" for r in rs])) if rs else float("nan")}

    out: dict = {"sets": {}, "categories": {}, "grippers": {}}
    for s in dict.fromkeys(r["set"] for r in runs):
        rs = [r for r in runs if r["set"] == s]
        out["sets"][s] = rate(rs) | {
            "first_grasp": float(np.mean([r["outcome"] == "success" and r.get("attempts", 1) == 1 for r in rs])),
            "regrasps": int(sum(len(r.get("regrasps", [])) for r in rs)),
            "breaks": int(sum(r["broken"] for r in rs)), "drops": int(sum(r["dropped"] for r in rs)),
            "over_limit": int(sum(r["force_limit_n"] is not None and r["peak_force_true_n"] > r["force_limit_n"] for r in rs))}
        out["categories"][s] = {c: rate([r for r in rs if r["category"] == c]) for c in sorted({r["category"] for r in rs})}
        out["grippers"][s] = {g: rate([r for r in rs if r["gripper"] == g]) for g in sorted({r["gripper"] for r in rs})}
    out["press"] = {s: press_settling([r for r in runs if r["set"] == s]) for s in out["sets"]}
    out["jaws_peak_true_n"] = {s: max((r["peak_force_true_n"] for r in runs if r["set"] == s and r["gripper"] == "parallel"),
                                      default=None) for s in out["sets"]}
    out["failures"] = [f"{r['object']} pose {r['pose']} ({r['gripper']}): {r['reason']}" for r in runs
                       if r["outcome"] != "success"]
    return out


def press_settling(runs: list[dict]) -> dict:
    """The bed's presses: how many pressed, and how many of those settled within PRESS_TOLERANCE of the target."""
    pressed = [r for r in runs if r.get("press_peak_n") and r.get("target_force_n")]
    within = [r for r in pressed if abs(r["press_peak_n"] / r["target_force_n"] - 1.0) <= PRESS_TOLERANCE]
    worst = max((abs(r["press_peak_n"] / r["target_force_n"] - 1.0) for r in pressed), default=None)
    true = [abs(r["press_true_n"] / r["target_force_n"] - 1.0) for r in pressed if r.get("press_true_n") is not None]
    return {"presses": len(pressed), "within": len(within), "worst_pct": None if worst is None else 100 * worst,
            "true_within": sum(e <= TRUE_PRESS_TOLERANCE for e in true), "true_worst_pct": 100 * max(true, default=0.0)
            if true else None, "true_median_pct": float(100 * np.median(true)) if true else None}


def markdown(s: dict, header: str) -> str:
    lines = [f"# Pick and place with the planner's choice\n\n{header}\n",
             "| set | runs | success | ... at the first grasp | regrasps | breaks | drops | over the limit |",
             "|---|---|---|---|---|---|---|---|"]
    for name, v in s["sets"].items():
        lines.append(f"| {name} | {v['runs']} | {100 * v['success']:.1f} % | {100 * v['first_grasp']:.1f} % | "
                     f"{v['regrasps']} | {v['breaks']} | {v['drops']} | {v['over_limit']} |")
    for title, key in (("category", "categories"), ("gripper", "grippers")):
        lines += [f"\n| set | {title} | runs | success |", "|---|---|---|---|"]
        for name, rows in s[key].items():
            lines += [f"| {name} | {k} | {v['runs']} | {100 * v['success']:.1f} % |" for k, v in rows.items()]
    lines += ["\n| set | bed presses | read within 15 % of the target | worst read | at the wrist within 20 % as it jammed "
              "| median, worst at the wrist | jaws' highest true grip force |", "|---|---|---|---|---|---|---|"]
    pct = lambda v: "-" if v is None else f"{v:.0f} %"  # noqa: E731
    for name, p in s["press"].items():
        jaws = s["jaws_peak_true_n"][name]
        lines.append(f"| {name} | {p['presses']} | {p['within']} | {pct(p['worst_pct'])} | {p.get('true_within', '-')} | "
                     f"{pct(p.get('true_median_pct'))}, {pct(p.get('true_worst_pct'))} | "
                     f"{'-' if jaws is None else f'{jaws:.1f} N'} |")
    lines += ["\n## Failures\n"] + [f"- {f}" for f in s["failures"]]
    return "\n".join(lines) + "\n"


def bench_pick_command(args: argparse.Namespace) -> int:
    """`gripcell bench pick`: the one loop's pick and place over the evaluation set (and --outside objects), resumable."""
    from app.planner.data import TRAIN_URDFS, evaluation_objects

    try:
        args.objects = int(args.objects or 30)
    except ValueError:
        raise BadInput(f"--objects must be a number for bench pick, got {args.objects!r}") from None
    args.out = args.out or Path("results/pick")
    if args.objects < 1 or args.poses < 1 or args.workers < 1 or args.fresh < 0:
        raise BadInput("--objects, --poses and --workers must be 1 or more, --fresh 0 or more")
    evaluation = [o for o in evaluation_objects(args.objects) if o.startswith("random_urdfs")][:args.objects]
    outside = list(OUTSIDE) if args.outside else []
    fresh = fresh_objects(args.fresh)
    train = fresh_objects(args.train, TRAIN_URDFS)
    gripper = args.gripper or "auto"
    sets = {**{o: "evaluation" for o in evaluation}, **{o: "outside" for o in outside}, **{o: "fresh" for o in fresh},
            **{o: "train" for o in train}}
    if args.force_source is not None:
        from perception.force import check_force_source

        try:
            check_force_source(args.force_source, None if gripper == "auto" else gripper)
        except (KeyError, WeightsError) as err:
            raise BadInput(f"--force-source: {err.args[0]}") from None
    jobs = [PickJob(o, p, args.scenario or "pick-top", gripper, name, args.force_source) for o, name in sets.items()
            for p in range(args.poses)]
    runs_dir = args.out / "runs"
    runs_dir.mkdir(parents=True, exist_ok=True)
    if not args.resume:  # a bench measures the code as it is: runs kept from another commit would hide a change
        for old in runs_dir.glob("*.json"):
            old.unlink()
    done = {}
    for job in jobs:
        path = runs_dir / f"{job.key}.json"
        try:
            done[job.key] = json.loads(path.read_text())
        except (OSError, ValueError):
            path.unlink(missing_ok=True)  # missing or cut short: run it again
    todo = [j for j in jobs if j.key not in done]
    print(f"bench pick: {len(jobs)} runs, {len(jobs) - len(todo)} done before, {len(todo)} to go", file=sys.stderr)

    def keep(row: dict) -> str:
        job = next(j for j in todo if j.object == row["object"] and j.pose == row["pose"])
        tmp = runs_dir / f"{job.key}.json.part"
        tmp.write_text(json.dumps(row))
        tmp.replace(runs_dir / f"{job.key}.json")  # whole or not at all
        return f"{row['object']} pose {row['pose']}: {row['outcome']} with {row['gripper']}"

    for row in run_pool(_one, todo, engine_from(args), keep):
        done[next(j.key for j in todo if j.object == row["object"] and j.pose == row["pose"])] = row
    runs = [done[j.key] for j in jobs]
    s = summary(runs)
    flags = (" --outside" if args.outside else "") + (f" --fresh {args.fresh}" if args.fresh else "") + (
        f" --train {args.train}" if args.train else "")
    flags += f" --force-source {args.force_source}" if args.force_source else ""
    header = (f"`gripcell bench pick --objects {args.objects} --poses {args.poses}{flags}`"
              f" ({args.scenario or 'pick-top'}, --gripper {gripper}) on {machine()}")
    (args.out / "pick.json").write_text(json.dumps({"header": header, "summary": s, "runs": runs}, indent=1))
    (args.out / "pick.md").write_text(markdown(s, header))
    print(json.dumps(s) if args.json else markdown(s, header))
    return EXIT_OK


def add_bench_pick_arguments(bench: argparse.ArgumentParser) -> None:
    bench.add_argument("--poses", type=int_in(1, 100), default=3, help="pick: poses per object")
    bench.add_argument("--outside", action="store_true", help="pick: also the pybullet_data objects outside both sets")
    bench.add_argument("--fresh", type=int_in(0, 300), default=0, help="pick: also N random_urdfs of 700 to 999, outside every set")
    bench.add_argument("--train", type=int_in(0, 500), default=0,
                       help="pick: also N of the planner's training random_urdfs (000 to 499): where to tune, not to judge")
    bench.add_argument("--gripper", default=None, help="pick, loop: the gripper (pick's default: auto, the planner's choice)")
