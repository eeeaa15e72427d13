"""The campaign subsystem's verb: `gripcell campaign FILE [--workers N] [--ray [ADDRESS]] [--resume] [--out DIR]`."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from app.errors import EXIT_FAILED, EXIT_OK, BadInput
from app.verbs import Handler, Subparsers, add_engine_arguments

RESULTS = "results.sqlite"


def register(sub: Subparsers) -> dict[str, Handler]:
    """Add the `campaign` verb; its handler."""
    camp = sub.add_parser("campaign", help="a grid of runs (objects x grippers x force sources x faults x seeds) on "
                          "a local pool or a Ray cluster, results in SQLite as each run ends")
    camp.add_argument("file", type=Path, help="the campaign file (YAML or TOML; see app/campaign/grid.py)")
    camp.add_argument("--out", type=Path, default=None, help="the campaign's folder (default results/campaign/<name>)")
    camp.add_argument("--resume", action="store_true", help="skip the runs already in OUT/results.sqlite")
    camp.add_argument("--json", action="store_true")
    add_engine_arguments(camp)
    return {"campaign": _campaign}


def engine_from(args: argparse.Namespace):  # noqa: ANN201 - an Engine
    """The engine the flags ask for: the local pool, or Ray (--ray, optionally with a cluster address)."""
    from app.campaign.engine import make_engine

    return make_engine(args.workers, args.ray if isinstance(args.ray, str) else None, use_ray=args.ray is not None)


def _campaign(args: argparse.Namespace) -> int:
    from app.campaign.engine import run_jobs
    from app.campaign.grid import expand, load_campaign, run_one
    from app.campaign.report import write_report
    from app.campaign.store import StoreError
    from app.run.scenario import ScenarioError

    try:
        spec = load_campaign(args.file)
        out = args.out or Path("results/campaign") / spec.name
        runs = expand(spec, out)
        store = _store(out, args.resume)
    except (ScenarioError, StoreError) as err:
        raise BadInput(str(err)) from None
    try:
        batch = run_jobs(run_one, runs, engine_from(args), _describe, store=store)
    except RuntimeError as err:  # Ray missing, or a cluster that cannot be reached
        raise BadInput(str(err)) from None
    s = write_report(list(store.finished().values()), out, f"{spec.name} ({args.file})")
    store.close()
    if args.json:
        print(json.dumps(s))
    else:
        print(f"{s['finished']} of {s['runs']} runs finished, success {100 * s['all']['success']:.1f} %; "
              f"report in {out}/campaign.{{md,json,png}}, rows in {out}/{RESULTS}")
    return EXIT_OK if not batch.errors else EXIT_FAILED


def _store(out: Path, resume: bool):  # noqa: ANN202 - a ResultStore
    from app.campaign.store import ResultStore, StoreError

    path = out / RESULTS
    if path.exists() and not resume:
        raise StoreError(f"{path} holds an earlier campaign: --resume to finish it, or another --out")
    return ResultStore(path)


def _describe(row: dict) -> str:
    return (f"{row['object']} {row.get('gripper', '?')} {row.get('force_source', '?')} seed {row['seed']}: "
            f"{row['outcome']} ({row.get('reason', '')[:60]})")
