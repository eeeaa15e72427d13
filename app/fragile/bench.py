"""`gripcell bench fragile`: the fragile suite with each force source, as a table, a JSON report and plots.

Every object of the suite (sim_cell/objects/fragile.yaml) is picked, carried and placed by the
`fragile` scenario with each force source, over several seeds (each seed moves the object's placement
and the sensors' noise). Success means lifted, carried, placed and not broken.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

import numpy as np

from app.campaign.commands import engine_from
from app.campaign.engine import Engine, as_engine, run_jobs
from app.campaign.store import ResultStore, resumable_store
from app.errors import EXIT_FAILED, EXIT_OK, BadInput
from app.machine import machine


def _scenario(obj: str, source: str, seed: int = 0, world: str = "clean"):  # noqa: ANN202 - an app.run.scenario.Scenario
    """The fragile scenario with one object, force source, seed and world."""
    from app.run.scenario import load_scenario, scenario_path

    base = load_scenario(scenario_path("fragile"))
    cell = dataclasses.replace(base.cell, object=obj, seed=seed)
    if world == "real":
        cell = cell.in_the_real_world()
    return dataclasses.replace(base, force_source=source, cell=cell)


def _one(job: tuple[str, str, int, bool, str]) -> dict:
    """One run of the fragile scenario (in a worker process): its result as a dict. The job's fourth field: the loop
    pipelined (its wrist frames rendered by a second process) or sequential; the fifth, the world."""
    from app.run.loop import run_scenario

    obj, source, seed, pipelined, world = job
    scenario = _scenario(obj, source, seed, world)
    result = run_scenario(scenario, "", None, pipelined=pipelined).to_json()
    return {"object": obj, "source": source, "seed": seed, "world": world} | {k: result[k] for k in (
        "outcome", "reason", "broken", "dropped", "peak_force_true_n", "target_force_n", "force_limit_n",
        "overshoot_pct", "time_to_hold_s", "hold_pressure_kpa", "slips", "contact_frames", "contact_frames_data_set",
        "real_time_factor", "pipelined")}


def aggregate(runs: list[dict]) -> dict:
    """Per source: success rate, breaks, drops, overshoot, time to a stable hold, contact detection."""
    out = {}
    for source in dict.fromkeys(r["source"] for r in runs):
        rs = [r for r in runs if r["source"] == source]
        frames = {k: sum(r["contact_frames"].get(k, 0) for r in rs) for k in ("tp", "fp", "tn", "fn")}
        coarse = {k: sum(r["contact_frames_data_set"].get(k, 0) for r in rs) for k in ("tp", "fp", "tn", "fn")}
        held = [r["time_to_hold_s"] for r in rs if r["time_to_hold_s"] is not None]
        gripped = [r["overshoot_pct"] for r in rs if r["time_to_hold_s"] is not None]
        out[source] = {
            "runs": len(rs),
            "success_rate": float(np.mean([r["outcome"] == "success" for r in rs])),
            "breaks": int(sum(r["broken"] for r in rs)),
            "drops": int(sum(r["dropped"] for r in rs)),
            "overshoot_pct": float(np.mean(gripped)) if gripped else float("nan"),
            "overshoot_max_pct": float(np.max(gripped)) if gripped else float("nan"),
            "time_to_hold_s": float(np.median(held)) if held else float("nan"),
            "false_contact_rate": frames["fp"] / max(frames["fp"] + frames["tn"], 1),
            "contact_recall": frames["tp"] / max(frames["tp"] + frames["fn"], 1),
            "false_contact_rate_0p1n": coarse["fp"] / max(coarse["fp"] + coarse["tn"], 1),
            "contact_recall_0p1n": coarse["tp"] / max(coarse["tp"] + coarse["fn"], 1),
            "slips": int(sum(r["slips"] for r in rs)),
        }
    return out


def _describe(r: dict) -> str:
    mark = "ok" if r["outcome"] == "success" else ("BROKE" if r["broken"] else "failed")
    return (f"{r['source']:<10} {r['object']:<11} seed {r['seed']}: {mark:<6} "
            f"peak {r['peak_force_true_n']:.2f} N of {r['force_limit_n']:.2f}")


def bench_fragile(objects: list[str], sources: list[str], seeds: int, workers: int | Engine,
                  log=lambda s: print(s, file=sys.stderr), store: ResultStore | None = None,  # noqa: ANN001
                  pipelined: bool = False, world: str = "clean") -> dict:
    """Run the objects with every source and seed on `workers` processes (or an engine); the report as a dict, with
    each suite's figures apart. With a store, each run is kept as it ends and the runs already there are not run
    again."""
    jobs = [(o, s, seed, pipelined, world) for s in sources for o in objects for seed in range(seeds)]
    start = time.perf_counter()
    batch = run_jobs(_one, jobs, as_engine(workers), _describe, log, store=store)  # in the jobs' order
    batch.raise_failures(jobs, "fragile runs")
    runs = batch.results
    suites = {name: aggregate([r for r in runs if r["object"] in members]) for name, members in _suites().items()
              if any(r["object"] in members for r in runs)}
    return {"sources": aggregate(runs), "suites": suites, "objects": objects, "seeds": seeds, "runs": runs,
            "pipelined": pipelined, "world": world, "wall_s": time.perf_counter() - start, "machine": machine()}


def _suites() -> dict[str, tuple[str, ...]]:
    """The fragile suites by name: the one the force data hold, the held-out one nothing was trained on, and the
    deformable objects (the `lstm` source's; its data are of seeds 100 and up, the bench's 0 to seeds - 1)."""
    from sim_cell.objects import DEFORMABLE_SUITE, FRAGILE_SUITE, HELD_OUT_FRAGILE

    return {"training": FRAGILE_SUITE, "held-out": HELD_OUT_FRAGILE, "deformable": DEFORMABLE_SUITE}


def table(report: dict) -> str:
    """The per-source table of each suite and the per-object success table, as Markdown."""
    lines = ["| suite | source | success | breaks | drops | overshoot mean / max | time to hold | false contacts | recall "
             "| at 0.1 N: false / recall | slips | runs |", "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for suite, name, s in [(suite, n, s) for suite, rows in report.get("suites", {"": report["sources"]}).items()
                           for n, s in rows.items()]:
        lines.append(f"| {suite} | {name} | {100 * s['success_rate']:.1f} % | {s['breaks']} | {s['drops']} | "
                     f"{s['overshoot_pct']:.1f} / {s['overshoot_max_pct']:.1f} % | {s['time_to_hold_s']:.2f} s | "
                     f"{100 * s['false_contact_rate']:.2f} % | {100 * s['contact_recall']:.1f} % | "
                     f"{100 * s['false_contact_rate_0p1n']:.2f} / {100 * s['contact_recall_0p1n']:.1f} % | "
                     f"{s['slips']} | {s['runs']} |")
    sources = list(report["sources"])
    lines += ["", "| object | declared break force | " + " | ".join(sources) + " |", "|---|---|" + "---|" * len(sources)]
    for obj in report["objects"]:
        rs = [r for r in report["runs"] if r["object"] == obj]
        cells = []
        for s in sources:
            mine = [r for r in rs if r["source"] == s]
            ok = sum(r["outcome"] == "success" for r in mine)
            extra = ", ".join(f"{n} {w}" for n, w in ((sum(r["broken"] for r in mine), "broke"),
                                                       (sum(r["dropped"] for r in mine), "dropped")) if n)
            cells.append(f"{ok}/{len(mine)}" + (f" ({extra})" if extra else ""))
        lines.append(f"| {obj} | {rs[0]['force_limit_n']:.1f} N | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def plot(report: dict, path: Path) -> None:
    """Success, breaks and drops per source, and each run's peak force against its object's limit."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sources = list(report["sources"])
    fig, (a, b) = plt.subplots(1, 2, figsize=(12, 4.2))
    x = np.arange(len(sources))
    for i, (key, label) in enumerate((("success_rate", "success %"), ("breaks", "breaks"), ("drops", "drops"))):
        vals = [report["sources"][s][key] * (100 if key == "success_rate" else 1) for s in sources]
        a.bar(x + (i - 1) * 0.27, vals, 0.27, label=label if i == 0 else f"{label} (runs)")
    a.set_xticks(x, sources)
    a.set_title(f"fragile suite, {report['seeds']} seeds per object")
    a.legend()
    colours = dict(zip(sources, ("tab:green", "tab:blue", "tab:orange", "tab:red")))
    for k, src in enumerate(sources):
        rs = [r for r in report["runs"] if r["source"] == src]
        jitter = 1.0 + 0.04 * (k - 1)  # side by side at each object's break force
        b.scatter([r["force_limit_n"] * jitter for r in rs], [r["peak_force_true_n"] / r["force_limit_n"] for r in rs],
                  s=16, label=src, c=colours[src])
    b.axhline(1.0, color="r", ls="--", lw=1, label="breaks above")
    b.set_xscale("log")
    b.set_xlabel("object break force (N)")
    b.set_ylabel("peak true grip force / break force")
    b.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def bench_fragile_command(args: argparse.Namespace) -> int:
    """`gripcell bench fragile [--seeds N] [--json]`: prints the table (or JSON); writes report and plot to --out."""
    from app.run.recorder import save_bench_report
    from app.run.scenario import ScenarioError, check_names

    args.out = args.out or Path("results/fragile")
    sources = [s for s in args.sources.split(",") if s]
    suites = _suites()
    objects = args.objects.split(",") if args.objects else \
        [o for name in suites if args.suite == name or (args.suite == "both" and name != "deformable")
         for o in suites[name]]
    if not sources or not objects:
        raise BadInput("--sources and --objects must name at least one each")
    try:
        for s in sources:  # each source once (a learned one checks its weights), then each object
            check_names(_scenario(objects[0], s))
        for o in objects:
            check_names(_scenario(o, sources[0]))
    except ScenarioError as err:
        raise BadInput(str(err)) from None
    args.out.mkdir(parents=True, exist_ok=True)
    store = resumable_store(args.out / "fragile_runs.sqlite", args.resume)  # each run as it ends
    try:
        report = bench_fragile(objects, sources, args.seeds, engine_from(args), store=store,
                               pipelined=not args.sequential, world=args.world)
    except RuntimeError as err:  # runs that failed to run (kept for --resume), or Ray missing
        print(f"gripcell: {err}", file=sys.stderr)
        return EXIT_FAILED
    finally:
        store.close()
    (args.out / "fragile.json").write_text(json.dumps(report, indent=1))
    loop = "sequential" if args.sequential else "pipelined"
    command = f"gripcell bench fragile --seeds {args.seeds} --sources {args.sources} --suite {args.suite} --world " \
              f"{args.world}{' --sequential' * args.sequential}"
    (args.out / "fragile.md").write_text(f"# {command}\n\n{report['machine']}, {report['wall_s']:.0f} s, the {loop} loop, "
                                         f"the {args.world} world\n\n{table(report)}\n")
    plot(report, args.out / "fragile.png")
    save_bench_report(args.out / "fragile.rrd", command, table(report), report["sources"])
    if args.json:
        print(json.dumps({"sources": report["sources"], "suites": report["suites"], "seeds": args.seeds,
                          "world": args.world, "machine": report["machine"]}))
    else:
        print(table(report))
        print(f"\n{len(report['runs'])} runs in {report['wall_s']:.0f} s on {report['machine']}; "
              f"report, plot and recording in {args.out}/fragile.{{md,json,png,rrd}}")
    return EXIT_OK
