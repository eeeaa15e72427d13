"""The `lstm` target of `collect`, `train` and `eval` (app.force owns the verbs): seed 002's poke data, one network,
and its evaluation."""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

from app.errors import EXIT_OK, BadInput
from app.verbs import int_in, number_in
from sim_cell.grippers import GRIPPERS

LSTM_PRESETS = ("seed", "last-step")  # the recurrent networks `--preset` picks (perception.force.lstm.config.PRESETS)


def add_lstm_options(col: argparse.ArgumentParser, tr: argparse.ArgumentParser, ev: argparse.ArgumentParser) -> None:
    """Options of the `lstm` target on the shared collect, train and eval subcommands."""
    col.add_argument("--sets", type=int_in(7, 1000), default=14, help="lstm: sets of four touches per material and "
                     "variation (the seed's 14)")
    col.add_argument("--materials", default=None, help="lstm: comma-separated materials (default: all)")
    col.add_argument("--placement-mm", type=number_in(0.0, 10.0), default=0.0, help="lstm: each set pokes within this "
                     "of the material's centre (mm; default 0: the seed's station, one spot)")
    col.add_argument("--grasp", default=None, metavar="GRIPPER", help="lstm: the one loop's grasps with this gripper "
                     "(jamming or origami3/origami2), wrist frames labelled by the load cell, for the lstm force source")
    col.add_argument("--runs", type=int_in(2, 10_000), default=40, help="lstm --grasp: collection runs (default 40)")
    tr.add_argument("--material", default=None, help="lstm: train on this material's sets only (default: all)")
    ev.add_argument("--epochs", type=int_in(1, 100_000), default=None, help="lstm: each network's epochs (default 30)")
    ev.add_argument("--materials", default=None, help="lstm: comma-separated materials (default: all)")
    ev.add_argument("--preset", default="seed", choices=LSTM_PRESETS, help="lstm: the recurrent network (seed: "
                    "Table 2's mean over steps; last-step: its last step's output)")  # train's --preset is shared


def _materials(text: str | None) -> tuple[str, ...]:
    from sim_cell.deformable import MATERIALS

    if text is None:
        return tuple(MATERIALS)
    names = tuple(n.strip() for n in text.split(",") if n.strip())
    unknown = [n for n in names if n not in MATERIALS]
    if unknown or not names:
        raise BadInput(f"--materials {text[:80]!r}: expected names among {', '.join(MATERIALS)}")
    return names


def collect_lstm(args: argparse.Namespace) -> int:
    """`gripcell collect lstm --out DIR [--sets N] [--materials A,B] [--placement-mm D] [--workers N]`: the poke
    sets, resumable."""
    from app.campaign.commands import engine_from
    from app.lstm.collect import collect
    from app.lstm.grasp_data import collect_grasps
    from perception.force.dataset import DatasetError

    if args.grasp is not None:
        if args.grasp not in GRIPPERS:
            raise BadInput(f"--grasp {args.grasp[:80]!r}: expected one of {', '.join(GRIPPERS)}")
        try:
            report = collect_grasps(args.out, args.grasp, args.runs, args.workers, engine=engine_from(args))
        except DatasetError as err:
            raise BadInput(str(err)) from None
        print(json.dumps(report) if args.json else f"{report['runs']} {args.grasp} runs in {args.out} "
              f"({report['new_runs']} new, {report['failed_runs']} failed, {report['wall_s']:.0f} s)")
        return EXIT_OK if report["failed_runs"] == 0 else 1
    try:
        report = collect(args.out, args.workers, args.sets, _materials(args.materials), args.seed,
                         engine=engine_from(args), placement_m=args.placement_mm / 1e3)
    except DatasetError as err:
        raise BadInput(str(err)) from None
    print(json.dumps(report) if args.json else f"{report['sets']} poke sets in {args.out} ({report['new_sets']} new, "
          f"{report['failed_sets']} failed, {report['wall_s']:.0f} s)")
    return EXIT_OK if report["failed_sets"] == 0 else 1


def train_lstm(args: argparse.Namespace) -> int:
    """`gripcell train lstm --data DIR [--material M] [--epochs N] [--preset P] [--out DIR]`: one network on every set (of M),
    validated on one set in seven; its weight file in OUT."""
    from app.lstm.evaluate import load
    from perception.force.dataset import DatasetError
    from perception.force.lstm.config import preset
    from perception.force.lstm.dataset import PokeDataset
    from perception.force.lstm.model import save_weights
    from perception.force.lstm.train import TrainConfig, train

    if _grasp_data(args.data):
        return _train_grasp(args)
    names = _materials(args.material)
    args.preset = args.preset or "seed"
    if args.preset not in LSTM_PRESETS:
        raise BadInput(f"--preset {args.preset!r}: expected one of {', '.join(LSTM_PRESETS)}")
    try:
        dataset = PokeDataset(args.data)
        recs = [r for name in names for v in ("normal", "light", "pose") for r in load(dataset, name, v)]
    except DatasetError as err:
        raise BadInput(str(err)) from None
    if len(recs) < 2:
        raise BadInput(f"{args.data}: {len(recs)} poke sets of {', '.join(names)}; training needs at least 2")
    val = recs[::7]
    tr = [r for r in recs if r not in val]
    cfg = TrainConfig(model=preset(args.preset), epochs=args.epochs or TrainConfig.epochs, seed=args.seed)
    log = lambda s: print(s, file=sys.stderr)  # noqa: E731
    net, hist = train([(r.features, r.force_n) for r in tr], [(r.features, r.force_n) for r in val], cfg, log)
    out = args.out or Path("reports/lstm")
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"lstm_{args.material or 'all'}{'' if args.preset == 'seed' else '_' + args.preset}.npz"
    metrics = {"val_mse": hist.best_val_mse, "best_epoch": hist.best_epoch, "train_sets": len(tr), "val_sets": len(val),
               "command": f"gripcell train lstm --data {args.data}" + (f" --material {args.material}" if args.material
                                                                         else "") + f" --epochs {cfg.epochs}"
               + (f" --preset {args.preset}" if args.preset != "seed" else "")}
    save_weights(path, net, metrics=metrics)
    print(json.dumps({"weights": str(path)} | metrics) if args.json else
          f"{path}: validation MSE {hist.best_val_mse:.5f} N^2 (epoch {hist.best_epoch})")
    return EXIT_OK


def _grasp_data(data: Path) -> bool:
    """Whether `data` holds grasp sequences (`gripcell collect lstm --grasp`), not poke sets."""
    from perception.force.dataset import DatasetError
    from perception.force.lstm.dataset import GraspSequenceDataset

    try:
        GraspSequenceDataset(data)  # reads and checks the manifest's format
    except DatasetError:
        return False  # the poke loader names what is wrong with it
    return True


def _train_grasp(args: argparse.Namespace) -> int:
    """`gripcell train lstm --data DIR [--ship | --out DIR]` on grasp sequences: the lstm source's network."""
    from app.lstm.grasp_data import train_shipped
    from perception.force.dataset import DatasetError

    if args.preset not in (None, "wrist"):
        raise BadInput(f"--preset {args.preset!r}: the lstm force source's network is the wrist preset")
    try:
        metrics = train_shipped(args.data, args.epochs or 60, args.seed, None if args.ship else
                                (args.out or Path("reports/lstm")))
    except (DatasetError, ValueError) as err:  # a data set whose runs are too short for one window
        raise BadInput(f"{args.data}: {err}") from None
    print(json.dumps(metrics) if args.json else
          f"{metrics['weights']}: validation MSE {metrics['val_mse']:.4f} N^2 (epoch {metrics['best_epoch']})")
    return EXIT_OK


def eval_lstm(args: argparse.Namespace) -> int:
    """`gripcell eval lstm [--data DIR] [--out DIR] [--trials N] [--epochs N] [--preset P] [--json]`: the seed's protocol and
    Tables 3 to 6 and 8 on the poke data; the report and figures in OUT."""
    from app.campaign.commands import engine_from
    from app.lstm.evaluate import EvalConfig, evaluate
    from app.lstm.report import summary, write
    from app.machine import machine
    from perception.force.dataset import DatasetError
    from perception.force.lstm.config import preset
    from perception.force.lstm.train import TrainConfig

    data, out = args.data or Path("data/lstm"), args.out or Path("reports/lstm")
    train_cfg = TrainConfig(model=preset(args.preset), epochs=args.epochs or TrainConfig.epochs)
    cfg = dataclasses.replace(EvalConfig(train=train_cfg), trials=args.trials or EvalConfig.trials)
    log = lambda s: print(s, file=sys.stderr)  # noqa: E731
    try:
        result = evaluate(data, out, cfg, log, _materials(args.materials), engine_from(args))
    except (DatasetError, ValueError) as err:
        raise BadInput(str(err)) from None
    except RuntimeError as err:  # trials that failed to run (the others are kept for the next run)
        print(f"gripcell: {err}", file=sys.stderr)
        return 1
    command = (f"gripcell eval lstm --data {data} --trials {cfg.trials} --epochs {train_cfg.epochs}"
               + (f" --preset {args.preset}" if args.preset != "seed" else ""))
    files = write(result, out, f"# {command}\n\n{machine()}; the LSTM is the `{args.preset}` preset; each network "
                                f"trained {train_cfg.epochs} epochs (Adagrad, lr {train_cfg.lr}, batches of {train_cfg.batch})")
    report = summary(result)
    if args.json:
        print(json.dumps(report | {"files": [str(f) for f in files]}))
    else:
        for name, m in report["materials"].items():
            print(f"{name}: MSE {m['mse']:.4f} N^2, PSNR {m['psnr_db']:.2f} dB (single frame {m['single_frame']['mse']:.4f})")
        for v, m in report["variations"].items():
            print(f"tube, {v}: MSE {m['mse']:.4f} N^2, PSNR {m['psnr_db']:.2f} dB")
        print(f"report: {files[0]}")
    return EXIT_OK
