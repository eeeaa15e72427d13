"""`gripcell calibrate planner`: each gripper's confidence fitted to what its top pick does through the one loop.

`train planner` fits the Platt calibration on every tried rectangle of the held-out images, but the
gripper choice reads it at one point only: the plan a frame gives. That point is the extreme of
hundreds of candidates, where a fit over all rectangles extrapolates, and it was fitted on a grasp and
hold, not on the product's task. Here the held-out training objects (the manifest's `val_objects`, never
the evaluation set) are put in fresh random poses, and each top-down gripper runs `gripcell run pick-top`
on them through the one loop (its plan, its closed-loop grip, the carry and the set-down); sigmoid(a s + b)
is refitted to the (plan's score, pick and place succeeded) pairs. The rankers' weights do not change; the
manifest records the fit. Each pose's key `held` is that success.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from app.campaign.commands import engine_from
from app.campaign.engine import run_jobs
from app.campaign.store import resumable_store
from app.errors import EXIT_FAILED, EXIT_OK, BadInput
from app.machine import machine
from app.planner.data import GRIPPER_NAMES
from app.verbs import add_engine_arguments, int_in

CALIBRATION_SEED_BASE = 20_000  # calibration poses: apart from the label poses (0, 1) and the evaluation's (10 000+)
FOLDS = 5  # cross-validation folds for the refit's reported log loss


PROTOCOL = "pick-top through the one loop: success is placed within tolerance, resting, unbroken"


@dataclass(frozen=True)
class CalibrationJob:
    object: str
    trial: int


def calibration_pose(job: CalibrationJob) -> dict:
    """Run each top-down gripper's pick and place on one pose through the one loop: its plan's raw score and
    whether it succeeded."""
    from app.run.loop import run_scenario
    from app.run.pick_bench import dropped_pose
    from app.run.scenario import load_scenario, scenario_path
    from perception.grasp.choice import NothingToGrasp

    base = load_scenario(scenario_path("pick-top"))
    out: dict = {"object": job.object, "trial": job.trial}
    for g in GRIPPER_NAMES:
        try:
            r = run_scenario(dropped_pose(base, job.object, CALIBRATION_SEED_BASE + job.trial, g), "", None)
        except NothingToGrasp:
            out[g] = None
            continue
        if g not in r.scores:  # ruled out (no rectangle it can take): no pick to learn from
            out[g] = None
            continue
        out[g] = {"score": r.scores[g], "held": r.outcome == "success", "reason": r.reason}
    return out


def rankers_digest(models: dict) -> str:
    """A digest of the rankers' weights and biases, not their Platt pairs: what a tried pose's score depends on."""
    h = hashlib.sha256()
    for g in sorted(models):
        h.update(g.encode())
        h.update(np.ascontiguousarray(models[g].weights, dtype=np.float64).tobytes())
        h.update(np.float64(models[g].bias).tobytes())
    return h.hexdigest()


def reused_poses(path: Path, digest: str) -> dict[tuple[str, int], dict]:
    """The tried poses of an earlier calibration report by (object, trial), if the same rankers made it.

    Scores and outcomes depend on the rankers' weights, the cell and the loop, which are deterministic, so
    those poses need not be tried again while the code stands; BadInput if the report cannot be read or came
    from other rankers or another protocol."""
    try:
        report = json.loads(path.read_text())
        poses, made_with, protocol = report["poses"], report["rankers_digest"], report.get("protocol")
        keyed = {(p["object"], int(p["trial"])): p for p in poses}
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise BadInput(f"--reuse {path}: not a calibration report with its rankers' digest ({err})") from None
    if made_with != digest:
        raise BadInput(f"--reuse {path}: made with other rankers than the shipped ones; its poses cannot be reused")
    if protocol != PROTOCOL:
        raise BadInput(f"--reuse {path}: its picks were tried as {protocol or 'grasp and hold'}, not {PROTOCOL}")
    return keyed


def _describe(p: dict) -> str:
    marks = ", ".join(f"{g} {'placed' if p[g] and p[g]['held'] else 'failed' if p[g] else 'ruled out'}"
                      for g in GRIPPER_NAMES)
    return f"{p['object']} pose {p['trial']}: {marks}"


def log_loss(p: np.ndarray, y: np.ndarray) -> float:
    """Mean negative log-likelihood (nats) of outcomes y under probabilities p."""
    p = np.clip(np.asarray(p, float), 1e-6, 1 - 1e-6)
    return float(-np.mean(y * np.log(p) + (1 - y) * np.log(1 - p)))


def cross_validated(scores: np.ndarray, held: np.ndarray, folds: int = FOLDS, seed: int = 0) -> np.ndarray:
    """Each pick's probability from a Platt fit on the other folds (an honest figure for the refit)."""
    from perception.grasp.ranker import fit_platt, platt_probability

    rng = np.random.default_rng(seed)
    fold = rng.permutation(len(scores)) % folds
    p = np.empty(len(scores))
    for k in range(folds):
        a, b = fit_platt(scores[fold != k], held[fold != k])
        p[fold == k] = platt_probability((a, b), scores[fold == k])
    return p


def gripper_fit(picks: list[dict]) -> tuple[tuple[float, float], dict]:
    """The refitted (a, b) of one gripper, and before/after figures on its picks."""
    from perception.grasp.ranker import fit_platt, score_auc

    s = np.array([p["score"] for p in picks])
    y = np.array([float(p["held"]) for p in picks])
    before = np.array([p["confidence"] for p in picks])
    if len(set(y)) < 2:  # every pick one way: no curve in the score can be told, only the rate (rule of succession)
        rate = (y.sum() + 1.0) / (len(y) + 2.0)
        platt, after, auc = (0.0, float(np.log(rate / (1.0 - rate)))), np.full(len(y), rate), None
    else:
        platt, after, auc = fit_platt(s, y), cross_validated(s, y), score_auc(s, y)
    metrics = {"picks": len(picks), "held_rate": float(y.mean()), "platt": list(platt),
               "top_score_auc": auc,  # does a higher top score hold more often? 0.5: it says nothing; None: one outcome
               "mean_confidence_before": float(before.mean()), "mean_confidence_after_cv": float(after.mean()),
               "log_loss_before": log_loss(before, y), "log_loss_after_cv": log_loss(after, y),
               "brier_before": float(np.mean((before - y) ** 2)), "brier_after_cv": float(np.mean((after - y) ** 2))}
    return platt, metrics


def reliability_plot(poses: list[dict], platts: dict, path: Path) -> None:
    """Per gripper: the success rate in score bins against the old and the refitted confidence curves."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from perception.grasp.ranker import platt_probability

    fig, axes = plt.subplots(1, len(GRIPPER_NAMES), figsize=(9, 3.6))
    for ax, g in zip(axes, GRIPPER_NAMES):
        picks = [p[g] for p in poses if p[g]]
        s = np.array([q["score"] for q in picks])
        y = np.array([q["held"] for q in picks], float)
        edges = np.quantile(s, np.linspace(0, 1, 6))
        bins = np.clip(np.searchsorted(edges, s, side="right") - 1, 0, 4)
        centres = [s[bins == k].mean() for k in range(5) if (bins == k).any()]
        rates = [y[bins == k].mean() for k in range(5) if (bins == k).any()]
        grid = np.linspace(s.min(), s.max(), 100)
        order = np.argsort(s)
        before = np.array([q["confidence"] for q in picks])
        ax.plot(s[order], before[order], label="before (all rectangles)")
        ax.plot(grid, platt_probability(platts[g], grid), label="refitted (top picks)")
        ax.plot(centres, rates, "ko", label="placed rate (quintiles)")
        ax.set_title(f"{g}: {len(picks)} top picks")
        ax.set_xlabel("top score")
        ax.set_ylim(-0.02, 1.02)
    axes[0].set_ylabel("P(pick and place succeeds)")
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_calibration(platts: dict, metrics: dict, command: str, folder: Path) -> None:
    """Replace each ranker's Platt pair and record the fit and its command in the manifest."""
    from perception.grasp.ranker import RankModel
    from perception.grasp.weights import load_manifest, load_weights, record_in_manifest, save_weights

    manifest = load_manifest(folder)
    models = load_weights(GRIPPER_NAMES, folder)
    models = {g: RankModel(m.weights, m.bias, platts[g]) for g, m in models.items()}
    save_weights(models, manifest["metrics"], manifest["commands"], folder)  # new checksums
    record_in_manifest("calibration", metrics, command, "gripcell calibrate planner", folder)


def calibrate_command(args: argparse.Namespace) -> int:
    """`gripcell calibrate planner`: refit each gripper's confidence on its top picks of held-out training objects."""
    from perception.grasp.weights import WEIGHTS_DIR, PlannerWeightsError, held_out_objects, load_weights

    args.out = args.out or Path("reports/planner")
    try:
        models = load_weights(GRIPPER_NAMES)
        digest = rankers_digest(models)
        objects = held_out_objects()
    except PlannerWeightsError as err:
        raise BadInput(f"the planner's weights: {err}") from None
    objects = objects[:args.objects] if args.objects else objects
    earlier = reused_poses(args.reuse, digest) if args.reuse else {}
    start = time.perf_counter()
    jobs = [CalibrationJob(o, t) for o in objects for t in range(args.poses)]
    todo = [j for j in jobs if (j.object, j.trial) not in earlier]
    if len(todo) < len(jobs):
        print(f"{len(jobs) - len(todo)} of {len(jobs)} poses reused from {args.reuse}", file=sys.stderr)
    args.out.mkdir(parents=True, exist_ok=True)
    store = resumable_store(args.out / "calibration_runs.sqlite", args.resume)  # each pose, keyed by these rankers
    try:
        batch = run_jobs(calibration_pose, todo, engine_from(args), _describe, store=store,
                         key=lambda j: f"{digest[:16]}:{j!r}")
    finally:
        store.close()
    try:
        batch.raise_failures(todo, "poses")
    except RuntimeError as err:  # the rest are kept for --resume
        print(f"gripcell: {err}", file=sys.stderr)
        return EXIT_FAILED
    tried = iter(batch.results)
    poses = [earlier.get((j.object, j.trial)) or next(tried) for j in jobs]
    for p in poses:  # "before": the shipped calibration, for new poses and those tried under an earlier one
        for g in GRIPPER_NAMES:
            if p[g]:
                p[g]["confidence"] = float(models[g].confidence(p[g]["score"]))
    platts, metrics = {}, {}
    for g in GRIPPER_NAMES:
        picks = [p[g] for p in poses if p[g]]
        if len(picks) < 2 * FOLDS:
            raise BadInput(f"{g}: {len(picks)} top picks, not enough to calibrate (at least {2 * FOLDS})")
        if len({q["held"] for q in picks}) < 2:
            print(f"calibrate planner: {g}: all {len(picks)} picks {'placed' if picks[0]['held'] else 'failed'}: a flat "
                  "calibration at (placed + 1) / (picks + 2); the score's slope needs both outcomes", file=sys.stderr)
        platts[g], metrics[g] = gripper_fit(picks)
    metrics.update({"objects": len(objects), "poses_per_object": args.poses, "protocol": PROTOCOL,
                    "wall_s": time.perf_counter() - start, "reused_poses": len(jobs) - len(todo), "machine": machine()})
    command = f"gripcell calibrate planner --poses {args.poses}" + \
              (f" --objects {args.objects}" if args.objects else "")
    if args.write:
        write_calibration(platts, metrics, command, WEIGHTS_DIR)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "calibration.json").write_text(json.dumps({**metrics, "rankers_digest": digest, "poses": poses}, indent=1))
    reliability_plot(poses, platts, args.out / "calibration.png")
    if args.json:
        print(json.dumps(metrics))
    else:
        for g in GRIPPER_NAMES:
            m = metrics[g]
            print(f"{g:<9} {m['picks']} picks, placed {100 * m['held_rate']:.1f} %: mean confidence "
                  f"{m['mean_confidence_before']:.3f} -> {m['mean_confidence_after_cv']:.3f} (cross-validated), log "
                  f"loss {m['log_loss_before']:.3f} -> {m['log_loss_after_cv']:.3f}, Brier {m['brier_before']:.3f} -> "
                  f"{m['brier_after_cv']:.3f}; top score AUC "
                  + ("- (one outcome)" if m["top_score_auc"] is None else f"{m['top_score_auc']:.3f}"))
        where = f"written to {WEIGHTS_DIR}" if args.write else "not written (--dry-run)"
        print(f"{metrics['wall_s']:.0f} s on {machine()}; calibration {where}; report in {args.out}/calibration.{{json,png}}")
    return EXIT_OK


def add_calibrate_command(sub: argparse._SubParsersAction) -> None:
    """`gripcell calibrate planner [--poses N] [--workers W] [--dry-run]`."""
    cal = sub.add_parser("calibrate", help="planner: refit each gripper's confidence on held-out training objects; "
                         "force: measure the physics estimate's error model and every force estimator on unseen objects")
    cal.add_argument("what", choices=["planner", "force"])
    cal.add_argument("--poses", type=int_in(1, 100), default=3, help="fresh random poses per held-out training object")
    cal.add_argument("--objects", type=int_in(0, 10_000), default=0, help="only the first N held-out objects (0: all)")
    add_engine_arguments(cal)
    cal.add_argument("--dry-run", dest="write", action="store_false", help="report the fit, leave the weights (and "
                     "their manifest) as they are")
    cal.add_argument("--out", type=Path, default=None, help="where the report goes (planner: calibration.{json,png} in "
                     "reports/planner; force: estimators.{md,json} and estimators_error.png in reports/force, "
                     "Table III's networks in its runs/)")
    cal.add_argument("--reuse", type=Path, default=None,
                     help="an earlier calibration.json of the same rankers: its tried poses are kept, not tried again")
    cal.add_argument("--resume", action="store_true", help="keep the poses an interrupted calibration left in "
                     "OUT/calibration_runs.sqlite (under the same rankers)")
    cal.add_argument("--json", action="store_true")
    from app.force.calibrate import add_force_options

    add_force_options(cal)
