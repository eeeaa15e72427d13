"""The force-estimation verbs: collect, train, eval and export (each with a `force` target), and `bench force`.

`collect`, `train` and `eval` also take a `planner` target, whose options and handlers are app.planner's.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import json
import sys
from pathlib import Path

from app.campaign.commands import engine_from
from app.errors import EXIT_FAILED, EXIT_INTERRUPTED, EXIT_OK, BadInput
from app.lstm.targets import add_lstm_options, collect_lstm, eval_lstm, train_lstm
from app.planner.commands import add_planner_options, collect_planner, eval_planner, train_planner
from app.verbs import ByTarget, Handler, Subparsers, add_engine_arguments, int_in


def register(sub: Subparsers) -> dict[str, Handler]:
    """Add the `collect`, `train`, `eval` and `export` verbs (each takes `force` as its target); their handlers."""
    col = sub.add_parser("collect", help="collect force data in the cell (seed 000's protocol)")
    col.add_argument("what", choices=["force", "planner", "lstm"])
    col.add_argument("--out", type=Path, required=True, help="data set directory (resumes if it exists)")
    col.add_argument("--episodes", type=int_in(1, 1_000_000), help="collect only the protocol's first N episodes")
    add_engine_arguments(col)
    col.add_argument("--seed", type=int_in(0, 2**32 - 1), default=0, help="protocol order and episode seeds")
    col.add_argument("--suite", default="seed000", choices=["seed000", "fragile", "shapes"],
                     help="seed000: the OriGripNet paper's objects, both designs; fragile: the fragile suite, origami3; "
                     "shapes: the cell's shapes and random_urdfs 000-499, both designs")
    col.add_argument("--world", default="clean", choices=["clean", "real"],  # EpisodeSpec.world's values
                     help="force: the clean cell, or the real world's wrist camera (noise, exposure) and grained table "
                     "(episodes of their own, beside the clean ones)")
    col.add_argument("--json", action="store_true")
    tr = sub.add_parser("train", help="train a force-estimation network")
    tr.add_argument("what", choices=["force", "joints", "planner", "lstm"])
    tr.add_argument("--data", type=Path, required=True)
    tr.add_argument("--variant", default="img+p+j", help="img, img+j, img+p, img+p+j or p+j")
    tr.add_argument("--preset", default=None, help="force: compact (default) or paper; lstm: seed (default) or last-step")
    tr.add_argument("--gripper", default="origami3", help="gripper design the network is for")
    tr.add_argument("--train-on", default=None, help="round, flat or round+flat test objects (default), with +fragile, "
                    "+fragile+shapes or +shapes the other suites too (--ship: default the shipped set of --gripper)")
    tr.add_argument("--background", default=None, help="train on one background only")
    tr.add_argument("--random", default="", help="feed random values in place of: p, j or p+j (Table II)")
    tr.add_argument("--epochs", type=int_in(1, 100_000), default=None,
                    help="passes over the training frames, exactly (default: the campaign's, 12, or more for a "
                    "force network of few frames, to make 1,400 optimiser steps)")
    tr.add_argument("--frame-stride", type=int_in(1, 1000), default=None, help="train on every n-th frame (default 3)")
    tr.add_argument("--out", type=Path, default=None, help="force: the campaign's directory (checkpoints in OUT/runs; "
                    "default reports/force); lstm: the weight file's (default reports/lstm)")
    tr.add_argument("--json", action="store_true")
    tr.add_argument("--seed", type=int_in(0, 2**32 - 1), default=0)
    tr.add_argument("--sensor-jitter", action="store_true", help="jitter both networks' training images with a camera's "
                    "read noise and exposure (the shipped networks were trained without)")
    tr.add_argument("--ship", action="store_true", help="force: train the shipped network of --gripper (on its shipped "
                    "training set, with its joint network) and ship it into the package, the other design's as it is")
    ev = sub.add_parser("eval", help="evaluate force estimation: the seed's tables on cell data")
    ev.add_argument("what", choices=["force", "planner", "lstm"])
    ev.add_argument("--data", type=Path, default=None, help="the data set (default data/force; lstm: data/lstm)")
    ev.add_argument("--out", type=Path, default=None, help="the report's directory (default reports/TARGET)")
    ev.add_argument("--quick", action="store_true", help="check the shipped weights on the small held-out set")
    ev.add_argument("--ship", action="store_true", help="copy the compact OriGripNet into the package with its quick set")
    ev.add_argument("--json", action="store_true")
    add_planner_options(col, tr, ev)
    add_lstm_options(col, tr, ev)
    ex = sub.add_parser("export", help="the shipped force networks as the ONNX graphs the loop runs, beside the weights "
                                       "and recorded in their manifest (--out DIR: written there, recorded nowhere)")
    ex.add_argument("what", choices=["force"])
    ex.add_argument("--out", type=Path, default=None)
    return {"collect": ByTarget({"force": _collect, "planner": _no_force_options(collect_planner),
                                 "lstm": _no_force_options(collect_lstm)}),
            "train": ByTarget({"force": _train, "joints": _train, "planner": train_planner, "lstm": train_lstm}),
            "eval": ByTarget({"force": _eval, "planner": eval_planner, "lstm": eval_lstm}), "export": _export}


def _no_force_options(handler: Handler) -> Handler:
    """A collection other than the force data's, refusing the options this module adds to the shared `collect`
    parser for the force data alone; still the other subsystem's handler (`functools.wraps`)."""
    @functools.wraps(handler)
    def run(args: argparse.Namespace) -> int:
        for option, default in (("suite", "seed000"), ("world", "clean")):
            if getattr(args, option) != default:
                raise BadInput(f"--{option} {getattr(args, option)}: only `gripcell collect force` takes it")
        return handler(args)
    return run


def _collect(args: argparse.Namespace) -> int:
    from app.force.collect import collect
    from perception.force.dataset import DatasetError

    try:
        report = collect(args.out, args.episodes, args.workers, args.seed, suite=args.suite, engine=engine_from(args),
                         world=args.world)
    except DatasetError as err:
        raise BadInput(str(err)) from None
    except KeyboardInterrupt:
        print("gripcell: collection interrupted; finished episodes are kept, run the same command to resume",
              file=sys.stderr)
        return EXIT_INTERRUPTED
    if args.json:
        print(json.dumps(report))
    else:
        print(f"{report['episodes']} episodes in {report['out']}; {report['new_frames']} new frames at "
              f"{report['frames_per_s_per_worker']:.1f} frames/s per worker ({report['frames_per_s']:.1f} frames/s "
              f"on {report['workers']} workers)")
    return EXIT_OK


def _train_config(args: argparse.Namespace):  # noqa: ANN202
    from perception.force.train import TrainConfig

    cfg = TrainConfig(seed=args.seed)
    if args.epochs is not None:
        cfg = dataclasses.replace(cfg, epochs=args.epochs, joint_epochs=args.epochs, mlp_epochs=args.epochs, min_steps=0)
    if args.frame_stride is not None:
        cfg = dataclasses.replace(cfg, frame_stride=args.frame_stride)
    if getattr(args, "sensor_jitter", False):
        cfg = dataclasses.replace(cfg, sensor_jitter=True)
    return cfg


def _train(args: argparse.Namespace) -> int:
    from app.force.campaign import TRAIN_SETS, Campaign, RunSpec
    from perception.force.dataset import DatasetError
    from perception.force.nets import PRESETS, Variant
    from perception.force.weights import WeightsError

    if args.ship and args.what == "force":
        from app.force.shipped import SHIP_TRAIN_ON

        args.train_on = args.train_on or SHIP_TRAIN_ON.get(args.gripper, "round+flat")
    args.train_on = args.train_on or "round+flat"
    args.preset = args.preset or "compact"
    if args.train_on not in TRAIN_SETS:
        raise BadInput(f"--train-on {args.train_on!r}: expected one of {', '.join(TRAIN_SETS)}")
    if args.preset not in PRESETS:
        raise BadInput(f"--preset {args.preset!r}: expected one of {', '.join(PRESETS)}")
    try:
        Variant.parse(args.variant, args.random)
        campaign = Campaign(args.data, args.out or Path("reports/force"), _train_config(args))
        if args.ship and args.what == "force":
            return _ship_one(campaign, args.gripper, args.train_on, args.json)
        if args.what == "joints":
            campaign.gripper(args.gripper, args.preset)
            report = {k: v for k, v in campaign.joint_report[(args.gripper, args.preset)].items() if k != "history"}
            path = campaign.runs / f"joints_{args.gripper}_{args.preset}.pt"
        else:
            spec = RunSpec(args.gripper, args.variant, args.train_on, args.background, args.random, args.preset)
            campaign.force_net(spec)
            path = campaign.runs / f"{spec.key}.pt"
            report = campaign.run_metrics(spec)
    except (ValueError, DatasetError, WeightsError) as err:
        raise BadInput(str(err)) from None
    print(json.dumps({"weights": str(path), **report}) if getattr(args, "json", False) else
          f"{path}: " + ", ".join(f"{k} {v:.4g}" for k, v in report.items() if isinstance(v, float)))
    return EXIT_OK


def _ship_one(campaign, gripper: str, train_on: str, as_json: bool) -> int:  # noqa: ANN001 - an app.force.Campaign
    """`gripcell train force --ship --gripper G [--train-on SET]`: G's network trained (or reloaded) on its shipped
    set (or SET) and shipped alone."""
    from app.force.shipped import SHIP_COMMANDS, ship
    from perception.force.origripnet import WEIGHTS_DIR

    if gripper not in ("origami3", "origami2"):
        raise BadInput(f"--gripper {gripper!r}: only the origami designs have force networks (origami3, origami2)")
    jitter = " --sensor-jitter" * campaign.cfg.sensor_jitter
    command = f"gripcell train force --ship --gripper {gripper} --train-on {train_on}{jitter} --data data/force"
    manifest = ship(campaign, WEIGHTS_DIR, SHIP_COMMANDS + [command], designs=(gripper,), train_on={gripper: train_on})
    entry = manifest["grippers"][gripper]
    if as_json:
        print(json.dumps({"gripper": gripper, "entry": entry, "quick": manifest["quick"]}))
    else:
        print(f"shipped {gripper} (trained on {entry['train_on']}) into {WEIGHTS_DIR}: " +
              ", ".join(f"{k} {v:.4g}" for k, v in entry["campaign"].items()))
    return EXIT_OK


def _eval(args: argparse.Namespace) -> int:
    from app.force.report import run_campaign
    from app.force.shipped import quick_check
    from perception.force.dataset import DatasetError
    from perception.force.weights import WeightsError

    args.data, args.out = args.data or Path("data/force"), args.out or Path("reports/force")
    try:
        from perception.force.origripnet import WEIGHTS_DIR

        ship_to = WEIGHTS_DIR if args.ship else None
        report = quick_check() if args.quick else run_campaign(args.data, args.out, ship_to=ship_to)
    except (DatasetError, WeightsError) as err:
        raise BadInput(str(err)) from None
    if args.json:
        print(json.dumps(report, default=float))
    elif args.quick:
        for line in report["lines"]:
            print(line)
    else:
        print(f"report: {args.out / 'report.md'}")
        for f in report["findings"]:
            print(f"  {f['claim']}: {'holds' if f['holds'] else 'does not hold'}")
        t4 = report["table4"]["img+p+j"]
        print(f"  Img+P+J on unseen objects: MSE {t4['mse']:.4f} N^2, MAE {t4['mae']:.3f} N, MAPE {t4['mape']:.2f} %")
    return EXIT_OK if not args.quick or report["ok"] else EXIT_FAILED


def bench_force(args: argparse.Namespace) -> int:
    """`gripcell bench force`: the force networks' latency per preset and runtime, as a table or JSON."""
    from app.force.bench import bench, print_table

    report = bench()
    if args.json:
        print(json.dumps(report))
    else:
        print_table(report)
    return EXIT_OK


def _export(args: argparse.Namespace) -> int:
    from perception.force.export import export_onnx
    from perception.force.weights import WeightsError

    try:
        paths = export_onnx(out=args.out)
    except WeightsError as err:
        raise BadInput(str(err)) from None
    for p in paths:
        print(p)
    return EXIT_OK
