"""The planner's verbs `plan`, `calibrate` and `probe`, and its targets `collect planner`, `train planner`, `eval planner`.

The planner targets share their verbs' parsers with the force targets (app.force.commands adds those
verbs); `add_planner_options` adds the planner's options to them.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from app.campaign.commands import engine_from
from app.errors import EXIT_INTERRUPTED, EXIT_OK, BadInput
from app.planner.calibration import add_calibrate_command, calibrate_command
from app.planner.ceiling import add_probe_command, ceiling_command
from app.planner.flat_probe import flat_command
from app.run.recording_file import RecordingFile, RecordingTargetError, reserve
from app.verbs import ByTarget, Handler, Subparsers, add_engine_arguments, int_in, number_in


def register(sub: Subparsers) -> dict[str, Handler]:
    """Add the `plan`, `calibrate` and `probe` verbs; their handlers."""
    add_plan_command(sub)
    add_calibrate_command(sub)
    add_probe_command(sub)
    from app.force.calibrate import calibrate_force_command

    return {"plan": plan_command, "calibrate": ByTarget({"planner": calibrate_command, "force": calibrate_force_command}),
            "probe": ByTarget({"planner": ceiling_command, "flat": flat_command})}


def add_planner_options(col: argparse.ArgumentParser, tr: argparse.ArgumentParser, ev: argparse.ArgumentParser) -> None:
    """Options of the `planner` target on the shared collect, train and eval subcommands."""
    col.add_argument("--urdfs", type=int_in(1, 10_000), default=160, help="planner: objects drawn from random_urdfs 000-499")
    col.add_argument("--poses", type=int_in(1, 100), default=2, help="planner: random poses per cell shape (URDFs get one)")
    col.add_argument("--trials", type=int_in(1, 1000), default=8, help="planner: jamming rectangles tried per image")
    col.add_argument("--parallel-trials", type=int_in(1, 1000), default=24, help="planner: parallel rectangles tried per image "
                     "(a parallel trial costs a tenth of a jamming one)")
    col.add_argument("--hold-s", type=number_in(0, 600.0, True), default=1.5, help="planner: hold time of a label trial (s)")
    col.add_argument("--held-out", action="store_true", help="planner: only the shipped rankers' held-out objects, "
                     "then pack their images with the rankers (the regression set and the rectangle metric's images)")
    tr.add_argument("--protocol", default="trials", choices=["trials", "seed"],
                    help="planner: every tried rectangle, or the seed's 3 good and 5 bad per image and gripper")
    tr.add_argument("--pointwise", type=number_in(0, 1e6), default=None, help="planner: weight of the ranker's term across "
                    "images (default 1; another value is an ablation, written to reports/planner/pointwise_W/)")
    ev.add_argument("--objects", type=int_in(0, 10_000), default=30, help="planner: objects spread over random_urdfs 500-699")
    ev.add_argument("--trials", type=int_in(1, 1000), default=None, help="planner: random poses per object (default 3); "
                    "lstm: the protocol's trials (default 5, the seed's)")
    ev.add_argument("--hold-s", type=number_in(0, 600.0, True), default=15.0, help="planner: Grasp-and-Hold time (s)")
    add_engine_arguments(ev)
    ev.add_argument("--resume", action="store_true", help="planner: keep the poses already in OUT/eval_runs.sqlite "
                    "(an interrupted evaluation goes on where it stopped)")
    ev.add_argument("--no-shapes", action="store_true", help="planner: leave out the cell's evaluation shapes")
    ev.add_argument("--against", type=Path, default=None, help="planner: an earlier report's planner.json, compared on "
                    "the same objects and pose indices (e.g. reports/planner/planner.json)")
    ev.add_argument("--labels", type=Path, default=None, help="planner: the rectangle metric on this label folder's "
                    "held-out images (default: the set shipped with the rankers)")


def collect_planner(args: argparse.Namespace) -> int:
    """`gripcell collect planner --out DIR`: label rectangles by trying them in the cell."""
    from app.planner.data import collect_labels, training_objects
    from perception.grasp.weights import PlannerWeightsError, held_out_objects

    trials = {"jamming": args.trials, "parallel": args.parallel_trials}
    try:
        objects = held_out_objects() if args.held_out else training_objects(args.urdfs, args.seed)
    except PlannerWeightsError as err:
        raise BadInput(str(err)) from None
    shapes = [o for o in objects if o.startswith("shape-")]
    try:
        report = collect_labels(shapes, args.poses, trials, args.hold_s, args.out, engine_from(args))
        more = collect_labels([o for o in objects if o not in shapes], 1, trials, args.hold_s, args.out, engine_from(args))
    except KeyboardInterrupt:
        print("gripcell: collection interrupted; finished images are kept, run the same command to resume",
              file=sys.stderr)
        return EXIT_INTERRUPTED
    total = {"images": report["images"] + more["images"], "wall_s": report["wall_s"] + more["wall_s"],
             "good": {k: report["good"][k] + more["good"][k] for k in report["good"]}, "out": str(args.out)}
    if args.held_out:
        total["held_out"] = pack_held_out(args)
    if args.json:
        print(json.dumps(total))
    else:
        print(f"{total['images']} new images in {args.out} ({total['wall_s']:.0f} s); good rectangles: "
              f"{total['good']['jamming']} jamming, {total['good']['parallel']} parallel")
    return EXIT_OK


def train_planner(args: argparse.Namespace) -> int:
    """`gripcell train planner --data DIR`: one ranker per gripper, calibrated, written with the package."""
    from app.planner.data import GRIPPER_NAMES, load_labels, read_label_image
    from perception.grasp.training import POINTWISE, Labels, train_gripper
    from perception.grasp.weights import HELD_OUT_FILE, WEIGHTS_DIR, save_weights

    pointwise = POINTWISE if args.pointwise is None else args.pointwise
    if not np.isfinite(pointwise) or pointwise < 0:
        raise BadInput("--pointwise must be 0 or more")
    try:
        data = load_labels(args.data)
    except ValueError as err:
        raise BadInput(str(err)) from None
    models, metrics = {}, {}
    for g, name in enumerate(GRIPPER_NAMES):
        rows = data.gripper == g
        labels = Labels(data.features[rows], data.held[rows], data.tried[rows], data.image[rows], data.objects)
        print(f"training the {name} ranker on {int(rows.sum())} rectangles of {len(set(data.image[rows]))} images",
              file=sys.stderr)
        models[name], metrics[name] = train_gripper(labels, args.protocol, args.seed, pointwise)
        m = metrics[name]
        print(f"  {name}: C {m['c']}, pairwise accuracy train {m['train_pairwise_accuracy']:.3f}, "
              f"held-out objects {m['val_pairwise_accuracy']:.3f}, AUC across held-out images {m['val_auc']:.3f}",
              file=sys.stderr)
    ablation = pointwise != POINTWISE
    commands = [f"gripcell collect planner --out {args.data}",
                f"gripcell train planner --data {args.data} --protocol {args.protocol}"
                + (f" --pointwise {pointwise:g}" if ablation else "")]
    if ablation:
        out = Path(f"reports/planner/pointwise_{pointwise:g}")
    else:
        out = WEIGHTS_DIR if args.protocol == "trials" else Path("reports/planner/seed_protocol")
    held_out = set(metrics[GRIPPER_NAMES[0]]["val_objects"])
    images = [read_label_image(f) for f, o in zip(data.files, data.objects) if o in held_out]
    metrics["held_out"] = write_held_out(images, models, out / HELD_OUT_FILE)
    save_weights(models, metrics, commands, out)
    Path("reports/planner").mkdir(parents=True, exist_ok=True)
    suffix = f"_pointwise_{pointwise:g}" if ablation else ""
    Path(f"reports/planner/train_{args.protocol}{suffix}.json").write_text(json.dumps(metrics, indent=1))
    if args.json:
        print(json.dumps(metrics))
    else:
        print(f"rankers written to {out}")
    return EXIT_OK


def write_held_out(images: list[dict], models: dict, path: Path) -> dict:
    """Pack held-out label images with the rankers; their pairwise accuracy and rectangle metric on them."""
    from app.planner.data import GRIPPER_NAMES, label_set, pack_images
    from app.planner.evaluation import rectangle_accuracy
    from perception.grasp.ranker import pairwise_accuracy

    pack_images(images, path)
    data = label_set(images)
    out: dict = {"images": len(images), "objects": len({str(d["object"]) for d in images})}
    for g, name in enumerate(GRIPPER_NAMES):
        rows = (data.gripper == g) & (data.tried == 1)
        out[name] = pairwise_accuracy(models[name], data.features[rows], data.held[rows], data.image[rows])
    out["rectangle"] = rectangle_accuracy(images, models)
    return out


def pack_held_out(args: argparse.Namespace) -> dict:
    """`collect planner --held-out`: the shipped rankers' held-out images of --out, packed with the rankers."""
    from app.planner.data import GRIPPER_NAMES, held_out_images
    from perception.grasp.weights import HELD_OUT_FILE, WEIGHTS_DIR, load_weights, record_in_manifest

    metrics = write_held_out(held_out_images(args.out), load_weights(GRIPPER_NAMES), WEIGHTS_DIR / HELD_OUT_FILE)
    command = f"gripcell collect planner --held-out --out {args.out}"
    record_in_manifest("held_out", metrics, command, "gripcell collect planner --held-out")
    print(f"{metrics['images']} held-out images packed in {WEIGHTS_DIR / HELD_OUT_FILE}; pairwise accuracy "
          f"{metrics['jamming']:.3f} jamming, {metrics['parallel']:.3f} parallel; rectangle metric "
          f"{metrics['rectangle']['mean']:.1f} %", file=sys.stderr)
    return metrics


def eval_planner(args: argparse.Namespace) -> int:
    """`gripcell eval planner [--out DIR] [--json]`: Table I in the cell, the rectangle metric, planning time."""
    from app.planner.report import evaluate_command

    return evaluate_command(args)


def add_plan_command(sub: Subparsers) -> None:
    """`gripcell plan --object NAME|URDF [--gripper G] [--out PNG]`."""
    plan = sub.add_parser("plan", help="plan grasps on an overhead image: the top rectangles per gripper")
    plan.add_argument("--object", required=True, help="object name or URDF path")
    plan.add_argument("--gripper", default="auto", help="jamming, parallel or auto (both, and the choice)")
    plan.add_argument("--seed", type=int_in(0, 2**32 - 1), default=0, help="the object's random pose")
    plan.add_argument("--top", type=int_in(1, 100), default=5, help="rectangles to draw per gripper")
    plan.add_argument("--out", type=Path, default=None, help="PNG of the overhead image with the rectangles")
    plan.add_argument("--force", action="store_true", help="replace the --record file if it exists")
    plan.add_argument("--record", type=Path, default=None, help="recording path (default recordings/plan-<time>.rrd)")
    plan.add_argument("--try", dest="try_it", action="store_true", help="then grasp, lift and hold with the choice")
    plan.add_argument("--hold-s", type=number_in(0, 600.0, True), default=15.0, help="hold time of --try (s)")
    plan.add_argument("--json", action="store_true")


def plan_command(args: argparse.Namespace) -> int:
    """Plan one pose of an object and show the top rectangles of each gripper with their scores."""
    from app.planner.data import GRIPPER_NAMES
    from perception.grasp.weights import PlannerWeightsError, load_weights
    from sim_cell.objects import resolve_object

    grippers = GRIPPER_NAMES if args.gripper == "auto" else (args.gripper,)
    if args.gripper != "auto" and args.gripper not in GRIPPER_NAMES:
        raise BadInput(f"unknown gripper {args.gripper!r} for the planner (known: auto, {', '.join(GRIPPER_NAMES)})")
    try:
        resolve_object(args.object)
        models = load_weights(grippers)
    except KeyError as err:
        raise BadInput(str(err.args[0])) from None
    except PlannerWeightsError as err:
        raise BadInput(str(err)) from None
    if args.out is not None and args.out.suffix.lower() not in (".png", ".jpg", ".jpeg"):
        raise BadInput(f"--out names the picture: a .png or .jpg path, got {str(args.out)[:200]}")
    try:
        recording = reserve(args.record, "plan", overwrite=args.force)
    except RecordingTargetError as err:
        raise BadInput(str(err)) from None
    try:
        return _plan_and_record(args, grippers, models, recording)
    except BaseException:
        recording.commit()  # whatever was recorded is kept; a run refused before recording leaves no file
        raise


def _plan_and_record(args: argparse.Namespace, grippers: tuple[str, ...], models: dict, recording: RecordingFile) -> int:
    import time

    import rerun as rr

    from app.planner.data import TABLE_RGB
    from app.run.recorder import log_plan
    from perception.grasp import planner
    from sim_cell.grasp_trial import GraspTrialCell, TrialConfig

    with GraspTrialCell(TrialConfig(object=args.object, seed=args.seed, hold_s=args.hold_s)) as cell:
        frame, _ = cell.overhead()
        start = time.perf_counter()
        scene = planner.prepare(frame, TABLE_RGB)
        ranked = {g: planner.rank(scene, g, models[g], args.top) for g in grippers}
        plan_s = time.perf_counter() - start
        if not scene.mask.any():
            raise BadInput(f"{args.object}: no object in the overhead image")
        choice = planner.choose(list(ranked.values()))
        result = {"object": args.object, "seed": args.seed, "plan_s": plan_s, "chosen": choice.gripper,
                  "grippers": {g: {"confidence": r.confidence, "rects": [
                      {"cx": x.cx, "cy": x.cy, "angle_deg": float(np.degrees(x.angle_rad)), "width_px": x.width_px,
                       "height_px": x.height_px, "score": float(s), "ranked_by": float(m)}
                      for x, s, m in zip(r.rects, r.scores, r.smoothed)]}
                      for g, r in ranked.items()}}
        if args.try_it:
            out = cell.try_grasp(choice.gripper, planner.to_grasp(scene, choice.rects[0], choice.gripper))
            result["tried"] = {"gripper": choice.gripper, "lifted": out.lifted, "held": out.held, "held_s": out.held_s}
    rec = rr.RecordingStream("gripcell", recording_id=f"plan-{time.time_ns()}")
    rec.save(str(recording.partial))
    log_plan(rec, "cameras/overhead", frame.rgb, {g: list(zip(r.rects, r.scores)) for g, r in ranked.items()},
             frame.depth)
    rec.log("plan/summary", rr.TextDocument(json.dumps(result, indent=1)), static=True)
    rec.flush()
    rec.disconnect()
    record = recording.commit()
    result["record"] = str(record)
    if args.out is not None:
        draw_plan(frame.rgb, ranked, args.out)
        result["png"] = str(args.out)
    if args.json:
        print(json.dumps(result))
    else:
        for g, r in ranked.items():
            best = result["grippers"][g]["rects"][0] if r.rects else None
            where = (f"best at ({best['cx']:.0f}, {best['cy']:.0f}) px, {best['angle_deg']:.0f} deg, "
                     f"score {best['score']:.2f}") if best else "no rectangle"
            print(f"{g:<9} P(success) {r.confidence:.2f}: {where}")
        print(f"choice: {choice.gripper}; planned in {plan_s:.3f} s; recording {record}"
              + (f"; picture {args.out}" if args.out else ""))
        if "tried" in result:
            t = result["tried"]
            print(f"tried with {t['gripper']}: {'held' if t['held'] else 'lost'} ({t['held_s']:.1f} s of {args.hold_s:g})")
    return EXIT_OK


def draw_plan(rgb: np.ndarray, ranked: dict, path: Path, scale: int = 4) -> None:
    """The overhead image, enlarged, with each gripper's top rectangles and their scores."""
    import cv2

    from app.run.recorder import RECT_COLOURS

    img = cv2.resize(rgb, (rgb.shape[1] * scale, rgb.shape[0] * scale), interpolation=cv2.INTER_NEAREST)
    for g, r in ranked.items():
        for k, (rect, score) in enumerate(zip(r.rects, r.scores)):
            pts = np.round(rect.corners() * scale).astype(np.int32)
            cv2.polylines(img, [pts], True, RECT_COLOURS[g], 3 if k == 0 else 1)
            cv2.putText(img, f"{score:.2f}", tuple(int(v) for v in pts[0]), cv2.FONT_HERSHEY_SIMPLEX, 0.4,
                        RECT_COLOURS[g], 1)
        cv2.putText(img, f"{g} P={r.confidence:.2f}", (6, 16 + 18 * list(ranked).index(g)), cv2.FONT_HERSHEY_SIMPLEX,
                    0.5, RECT_COLOURS[g], 1)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        written = cv2.imwrite(str(path), cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
    except (OSError, cv2.error) as err:
        raise BadInput(f"cannot write picture {path}: {err}") from None
    if not written:  # OpenCV answers an unknown extension or an unwritable path with False, not an error
        raise BadInput(f"cannot write picture {path} (a .png or .jpg path in a writable folder)")
