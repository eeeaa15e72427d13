"""`gripcell bench campaign`: runs per minute of the engine with 1 and 2 workers, locally and on a local Ray
cluster, and what larger campaigns would take on a cluster, from the measured per-run cost.

The grid is the default pick cut at 2 s of sim time (app/scenarios/campaigns/scaling.yaml): every run does the
whole start of a real run (a cell, the plan, the loop), so its cost is a campaign's, not an empty task's.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from functools import partial
from pathlib import Path

from app.campaign.engine import LocalEngine, RayEngine, run_jobs
from app.campaign.grid import expand, load_campaign, run_one
from app.errors import EXIT_OK
from app.machine import machine
from app.run.scenario import SCENARIO_DIR

GRID = SCENARIO_DIR / "campaigns" / "scaling.yaml"
PLANNER_REPORT = Path("reports/planner/planner.json")  # the shipped evaluation: its wall time per pose


def measure(runs: int, with_ray: bool, log=lambda s: print(s, file=sys.stderr)) -> dict:  # noqa: ANN001
    """Wall time and runs per minute of `runs` runs on each engine."""
    spec = load_campaign(GRID)
    jobs = expand(spec, Path("."))[:runs]
    engines = [LocalEngine(1), LocalEngine(2)] + ([RayEngine(1), RayEngine(2)] if with_ray else [])
    rows = {}
    for engine in engines:
        name = f"{engine.name}-{engine.workers}"
        log(f"bench campaign: {runs} runs on {name}")
        ends: list[float] = []
        start = time.perf_counter()
        batch = run_jobs(run_one, jobs, engine, partial(_stamp, ends), log)
        wall = time.perf_counter() - start
        # steady state: from the end of each worker's first run (its start-up: spawn, imports, a cluster) to the last
        first = engine.workers
        steady = 60 * (len(ends) - first) / (ends[-1] - ends[first - 1]) if len(ends) > first else float("nan")
        rows[name] = {"wall_s": wall, "runs_per_min": 60 * runs / wall, "steady_runs_per_min": steady,
                      "failed": len(batch.errors)}
    return rows


def _stamp(ends: list[float], row: dict) -> str:
    """A progress line's text, noting when the run ended."""
    ends.append(time.perf_counter())
    return f"{row['object']} seed {row['seed']}"


def projections(rows: dict, cores_per_node: int = 2) -> dict:
    """From the 1-worker cost per run and the 2-worker efficiency here: the planner's 200-object evaluation and a
    10,000-grasp campaign on clusters of 1 to 32 such nodes (hours)."""
    per_run_s = 60 / rows["local-1"]["steady_runs_per_min"]
    efficiency = rows["local-2"]["steady_runs_per_min"] / (2 * rows["local-1"]["steady_runs_per_min"])
    slots_per_core = min(efficiency, 1.0)  # a measured efficiency over 100 % is noise: never project above linear
    planner = json.loads(PLANNER_REPORT.read_text()) if PLANNER_REPORT.is_file() else None
    pose_s = planner["wall_s"] * 2 / planner["combined"]["poses"] if planner else None  # measured on 2 workers
    out = {"per_run_s": per_run_s, "efficiency_2_workers": efficiency, "pose_s": pose_s, "nodes": {}}
    for nodes in (1, 4, 8, 32):
        slots = nodes * cores_per_node * slots_per_core
        out["nodes"][nodes] = {"campaign_10000_h": 10_000 * per_run_s / slots / 3600,
                               "planner_eval_200_h": 621 * pose_s / slots / 3600 if pose_s else None}
    return out


def markdown(rows: dict, proj: dict, runs: int) -> str:
    base, steady = rows["local-1"]["runs_per_min"], rows["local-1"]["steady_runs_per_min"]
    lines = [f"# gripcell bench campaign --runs {runs}", "", f"{machine()}", "",
             "Runs per minute over the whole batch (start-up included), and in steady state (from the end of each "
             "worker's first run to the last run's end).", "",
             "| engine | wall (s) | runs per minute | against local-1 | steady runs per minute | against local-1 | failed |",
             "|---|---|---|---|---|---|---|"]
    lines += [f"| {n} | {r['wall_s']:.1f} | {r['runs_per_min']:.1f} | {r['runs_per_min'] / base:.2f}x | "
              f"{r['steady_runs_per_min']:.1f} | {r['steady_runs_per_min'] / steady:.2f}x | {r['failed']} |"
              for n, r in rows.items()]
    lines += ["", f"Per run {proj['per_run_s']:.2f} s on one worker; 2 workers at {100 * proj['efficiency_2_workers']:.0f} % "
              "efficiency. On N nodes like this one (2 cores each, that efficiency, at most 100 %):", "",
              "| nodes | 10,000-grasp campaign (h) | 200-object planner evaluation, 621 poses (h) |", "|---|---|---|"]
    for n, p in proj["nodes"].items():
        planner = f"{p['planner_eval_200_h']:.2f}" if p["planner_eval_200_h"] is not None else "-"
        lines.append(f"| {n} | {p['campaign_10000_h']:.2f} | {planner} |")
    return "\n".join(lines) + "\n"


def bench_campaign(args: argparse.Namespace) -> int:
    """`gripcell bench campaign [--runs N] [--ray]`: the scaling table, written to --out (default results/campaign)."""
    runs = args.runs
    rows = measure(runs, args.ray is not None)
    proj = projections(rows)
    out = args.out or Path("results/campaign")
    out.mkdir(parents=True, exist_ok=True)
    (out / "scaling.json").write_text(json.dumps({"runs": runs, "engines": rows, "projections": proj,
                                                  "machine": machine()}, indent=1))
    (out / "scaling.md").write_text(markdown(rows, proj, runs))
    print(json.dumps({"engines": rows, "projections": proj}) if args.json else markdown(rows, proj, runs))
    return EXIT_OK
