"""The run subsystem's verbs: `run`, `inspect`, `view` and `bench`.

`bench` is one verb over five targets: `loop`, `pick` and `slip` are this subsystem's, `force` is app.force's
and `fragile` app.fragile's; each target's handler stays in the subsystem that owns it.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import tempfile
import time
from pathlib import Path

import numpy as np

from app.errors import EXIT_FAILED, EXIT_OK, BadInput
from app.force.commands import bench_force
from app.fragile.bench import bench_fragile_command
from app.run.pick_bench import add_bench_pick_arguments, bench_pick_command
from app.run.slip_bench import add_bench_slip_arguments, bench_slip_command
from app.verbs import ByTarget, Handler, Subparsers
from sim_cell.faults import FAULTS
from sim_cell.grippers import GRIPPERS


def register(sub: Subparsers) -> dict[str, Handler]:
    """Add the `run`, `inspect`, `view` and `bench` verbs; their handlers."""
    _add_run(sub)
    ins = sub.add_parser("inspect", help="summarise a recording")
    ins.add_argument("file", type=Path)
    ins.add_argument("--json", action="store_true")
    view = sub.add_parser("view", help="open a recording in the Rerun viewer")
    view.add_argument("file", type=Path)
    view.add_argument("--web", action="store_true", help="serve the web viewer on 127.0.0.1")
    view.add_argument("--port", type=int, default=9090, help="web viewer port")
    _add_bench(sub)
    return {"run": _run, "inspect": _inspect, "view": _view,
            "bench": ByTarget({"loop": _bench_loop, "force": bench_force, "fragile": bench_fragile_command,
                               "pick": bench_pick_command, "slip": bench_slip_command})}


def _add_run(sub: Subparsers) -> None:
    run = sub.add_parser("run", help="run a scenario")
    run.add_argument("scenario", nargs="?", help="a built-in scenario (pick-and-place, fragile) or a YAML or TOML "
                     "scenario file (default: pick-and-place)")
    run.add_argument("--gripper", help=f"{', '.join(GRIPPERS)} or auto (the planner chooses on the overhead image)")
    run.add_argument("--object", help="object name or URDF path")
    run.add_argument("--background", help="white, green or black")
    run.add_argument("--force-source", help="force source: oracle (the load cell), origripnet (the wrist camera) "
                     "or open-loop (a fixed pressure per object class)")
    run.add_argument("--break-force", type=float, help="make the object fragile: it breaks above this true force (N), "
                     "which also caps the force limit")
    run.add_argument("--force-limit", type=float, help="the grip force never to exceed (N)")
    run.add_argument("--mass", type=float, help="the object's mass (kg)")
    run.add_argument("--fault", help="inject a sensing fault: " + ", ".join(FAULTS))
    run.add_argument("--seed", type=int)
    run.add_argument("--gui", action="store_true", help="open PyBullet's GUI")
    run.add_argument("--record", type=Path, help="recording path (default recordings/<scenario>-<timestamp>.rrd)")
    run.add_argument("--json", action="store_true", help="print the result as one JSON object")


def _add_bench(sub: Subparsers) -> None:
    """One `bench` verb with every target's flags (several are shared: --objects, --out, --workers, --gripper)."""
    bench = sub.add_parser("bench", help="benchmarks: the loop's real-time factor, the force networks' latency")
    bench.add_argument("what", choices=["loop", "force", "fragile", "pick", "slip"])
    bench.add_argument("--json", action="store_true")
    bench.add_argument("--force-source", default=None)
    bench.add_argument("--scenario", default=None, help="loop: a built-in scenario or a scenario file (default: pick-and-place)")
    bench.add_argument("--seeds", type=int, default=3, help="fragile: runs per object and force source")
    bench.add_argument("--sources", default="oracle,origripnet,open-loop", help="fragile: force sources to compare")
    bench.add_argument("--objects", default=None, help="fragile: comma-separated objects (default: the whole suite); "
                       "pick: how many of the evaluation set's random_urdfs (default 30)")
    bench.add_argument("--workers", type=int, default=2, help="fragile: parallel cells")
    bench.add_argument("--out", type=Path, default=None, help="fragile, pick: where the report goes (reports/fragile, "
                       "reports/pick)")
    add_bench_pick_arguments(bench)
    add_bench_slip_arguments(bench)


def _scenario(args: argparse.Namespace):  # noqa: ANN202
    from app.run.scenario import DEFAULT_SCENARIO, ScenarioError, check_names, load_scenario, scenario_path
    from sim_cell.faults import FaultConfig

    path = scenario_path(args.scenario) if getattr(args, "scenario", None) else DEFAULT_SCENARIO
    try:
        scenario = load_scenario(path)
    except ScenarioError as err:
        raise BadInput(str(err)) from None
    overrides = {k: getattr(args, k, None) for k in ("gripper", "object", "background", "seed")}
    overrides["gui"] = True if getattr(args, "gui", False) else None  # a flag only switches on
    overrides["break_force_n"] = getattr(args, "break_force", None)
    overrides["object_mass_kg"] = getattr(args, "mass", None)
    limit = getattr(args, "force_limit", None)
    for flag, value in (("--break-force", overrides["break_force_n"]), ("--mass", overrides["object_mass_kg"]),
                        ("--force-limit", limit)):
        if value is not None and not (np.isfinite(value) and value > 0):
            raise BadInput(f"{flag} must be positive, got {value}")
    if overrides["seed"] is not None and overrides["seed"] < 0:
        raise BadInput(f"--seed must be 0 or more, got {overrides['seed']}")
    if getattr(args, "fault", None):
        try:
            overrides["fault"] = FaultConfig(args.fault)
        except KeyError as err:
            raise BadInput(err.args[0]) from None
    cell = dataclasses.replace(scenario.cell, **{k: v for k, v in overrides.items() if v is not None})
    scenario = dataclasses.replace(scenario, cell=cell)
    if limit is not None:
        scenario = dataclasses.replace(scenario, grasp=dataclasses.replace(scenario.grasp, force_limit_n=limit))
    if getattr(args, "force_source", None):
        scenario = dataclasses.replace(scenario, force_source=args.force_source)
    try:
        check_names(scenario)
    except ScenarioError as err:
        raise BadInput(str(err)) from None
    return scenario, path.read_text()


def _record_path(args: argparse.Namespace, name: str) -> Path:
    path = args.record or Path("recordings") / f"{name}-{time.strftime('%Y%m%d-%H%M%S')}.rrd"
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(path, "wb"):
            pass
    except OSError as err:
        raise BadInput(f"cannot write recording {path}: {err.strerror}") from None
    return path


def _run(args: argparse.Namespace) -> int:
    from app.run.loop import run_scenario

    scenario, text = _scenario(args)
    path = _record_path(args, scenario.name)
    try:
        result = run_scenario(scenario, text, path)
    except ValueError as err:  # nothing to grasp in the overhead frame, or unusable planner weights
        path.unlink(missing_ok=True)
        raise BadInput(str(err)) from None
    if args.json:
        print(json.dumps(result.to_json()))
    else:
        print(f"{result.outcome}: {result.reason}")
        conf = ", ".join(f"{g} {p:.2f}" for g, p in result.confidence.items())
        print(f"gripper {result.gripper} ({'chosen by the planner' if result.chosen_by == 'planner' else 'as asked'}; "
              f"P(success) {conf}; planned in {result.plan_s:.2f} s); force from {result.force_source}")
        print(f"peak grip force {result.peak_force_true_n:.2f} N (limit {result.force_limit_n:.2f} N), "
              f"sim {result.sim_time_s:.1f} s in {result.wall_time_s:.1f} s wall "
              f"(real-time factor {result.real_time_factor:.2f})")
        if result.slips or result.fault or result.broken:
            broken = f"yes, at {result.broken_at_s:.2f} s" if result.broken else "no"
            print(f"slips answered {result.slips}; sensing fault: {result.fault or 'none'}; broken: {broken}")
        print(f"recording: {result.recording}")
    return EXIT_OK if result.outcome == "success" else EXIT_FAILED


def _inspect(args: argparse.Namespace) -> int:
    from app.run.inspect_rrd import RecordingError, summarise

    try:
        summary = summarise(args.file)
    except RecordingError as err:
        raise BadInput(str(err)) from None
    print(json.dumps(dataclasses.asdict(summary)) if args.json else summary.text())
    return EXIT_OK


def _view(args: argparse.Namespace) -> int:
    from app.run.inspect_rrd import RecordingError, read_recording
    from app.run.viewer import view

    try:
        read_recording(args.file)
    except RecordingError as err:
        raise BadInput(str(err)) from None
    return view(args.file, args.web, web_port=args.port)


def _bench_loop(args: argparse.Namespace) -> int:
    """`gripcell bench loop`: the scenario with both cameras and recording on; real-time factor and section shares."""
    from app.run.bench import bench_loop

    scenario, text = _scenario(args)
    with tempfile.TemporaryDirectory() as tmp:
        report = bench_loop(scenario, text, Path(tmp) / "bench.rrd")
    if args.json:
        print(json.dumps(report))
    else:
        print(f"real-time factor {report['real_time_factor']:.2f} (sim {report['sim_time_s']:.1f} s, "
              f"loop wall {report['loop_wall_s']:.2f} s, outcome {report['outcome']}) on {report['machine']}")
        for name, share in report["sections"].items():
            print(f"  {name:<11}{share * 100:5.1f} %  {report['section_seconds'][name]:.3f} s")
    return EXIT_OK
