"""The run subsystem's verbs: `run`, `inspect`, `view` and `bench`.

`bench` is one verb over five targets: `loop`, `pick` and `slip` are this subsystem's, `force` is app.force's
and `fragile` app.fragile's; each target's handler stays in the subsystem that owns it.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import tempfile
from pathlib import Path

from app.campaign.scaling import bench_campaign
from app.errors import EXIT_FAILED, EXIT_OK, BadInput
from app.force.commands import bench_force
from app.fragile.bench import bench_fragile_command
from app.planner.speed import add_bench_planner_arguments, bench_planner_command
from app.run.pick_bench import add_bench_pick_arguments, bench_pick_command
from app.run.recording_file import RecordingFile, RecordingTargetError, reserve
from app.run.slip_bench import add_bench_slip_arguments, bench_slip_command
from app.verbs import ByTarget, Handler, Subparsers, add_engine_arguments, int_in
from sim_cell.errors import ObjectDataError
from sim_cell.faults import FAULTS
from sim_cell.grippers import GRIPPERS


def register(sub: Subparsers) -> dict[str, Handler]:
    """Add the `run`, `inspect`, `view` and `bench` verbs; their handlers."""
    _add_run(sub)
    ins = sub.add_parser("inspect", help="summarise a recording, or compare a folder of them side by side")
    ins.add_argument("file", type=Path, help="a .rrd recording, or a folder of them")
    ins.add_argument("--json", action="store_true")
    view = sub.add_parser("view", help="open a recording in the Rerun viewer")
    view.add_argument("file", type=Path)
    view.add_argument("--web", action="store_true", help="serve the web viewer on 127.0.0.1")
    view.add_argument("--port", type=int_in(1, 65535), default=9090, help="web viewer port")
    _add_bench(sub)
    return {"run": _run, "inspect": _inspect, "view": _view,
            "bench": ByTarget({"loop": _bench_loop, "force": bench_force, "fragile": bench_fragile_command,
                               "pick": bench_pick_command, "slip": bench_slip_command, "campaign": bench_campaign,
                               "planner": bench_planner_command})}


def _add_run(sub: Subparsers) -> None:
    run = sub.add_parser("run", help="run a scenario")
    run.add_argument("scenario", nargs="?", help="a built-in scenario (pick-and-place, fragile) or a YAML or TOML "
                     "scenario file (default: pick-and-place)")
    run.add_argument("--gripper", help=f"{', '.join(GRIPPERS)} or auto (the planner chooses on the overhead image)")
    run.add_argument("--object", help="object name or URDF path")
    run.add_argument("--background", help="white, green or black")
    run.add_argument("--force-source", help="force source: oracle (the load cell), origripnet (the wrist camera), "
                     "fused, physics, lstm (seed 002's LSTM on the wrist frames: a deformable object's grip, the "
                     "bed's press) or open-loop (a fixed pressure per object class)")
    run.add_argument("--break-force", type=float, help="make the object fragile: it breaks above this true force (N), "
                     "which also caps the force limit")
    run.add_argument("--force-limit", type=float, help="the grip force never to exceed (N)")
    run.add_argument("--mass", type=float, help="the object's mass (kg)")
    run.add_argument("--fault", help="inject a sensing fault: " + ", ".join(FAULTS))
    run.add_argument("--seed", type=int)
    run.add_argument("--gui", action="store_true", help="open PyBullet's GUI")
    run.add_argument("--record", type=Path, help="recording path (default recordings/<scenario>-<timestamp>.rrd)")
    run.add_argument("--force", action="store_true", help="replace the --record file if it exists")
    run.add_argument("--json", action="store_true", help="print the result as one JSON object")
    run.add_argument("--sequential", action="store_true", help="render every camera frame on the control core (the "
                     "reference loop; by default the wrist frames are rendered on the other core, to the same run)")


def _add_bench(sub: Subparsers) -> None:
    """One `bench` verb with every target's flags (several are shared: --objects, --out, --workers, --gripper)."""
    bench = sub.add_parser("bench", help="benchmarks: the loop's real-time factor, the force networks' latency")
    bench.add_argument("what", choices=["loop", "force", "fragile", "pick", "slip", "campaign", "planner"])
    bench.add_argument("--json", action="store_true")
    bench.add_argument("--force-source", default=None)
    bench.add_argument("--scenario", default=None, help="loop: a built-in scenario or a scenario file (default: "
                       "pick-and-place, fragile and pick-top)")
    bench.add_argument("--seeds", type=int_in(1, 1000), default=3, help="fragile: runs per object and force source")
    bench.add_argument("--sources", default="oracle,origripnet,open-loop", help="fragile: force sources to compare")
    bench.add_argument("--objects", default=None, help="fragile: comma-separated objects (default: the whole suite); "
                       "pick: how many of the evaluation set's random_urdfs (default 30)")
    bench.add_argument("--suite", choices=["training", "held-out", "both", "deformable"], default="both",
                       help="fragile: the suite the force data hold (training), the one nothing was trained or tuned "
                       "on (held-out), both side by side, or the deformable objects (soft-sponge, ...)")
    bench.add_argument("--world", choices=["real", "clean"], default="real",
                       help="fragile: real (break forces drawn +-20 %% around the declared, the wrist camera's noise "
                       "and exposure, grained tables) or clean (the simulation as the force data saw it)")
    add_engine_arguments(bench)
    bench.add_argument("--resume", action="store_true", help="fragile: keep the runs already in OUT/fragile_runs.sqlite; "
                       "pick: the runs already in OUT/runs/ (a stopped bench goes on)")
    bench.add_argument("--out", type=Path, default=None, help="fragile, pick, slip: where the report goes (default "
                       "results/<target>, ignored by git; the shipped ones: --out reports/<target>)")
    bench.add_argument("--sequential", action="store_true", help="loop: the sequential loop only; fragile: run every "
                       "scenario on the sequential loop (the reference: every camera frame rendered on the control core)")
    add_bench_pick_arguments(bench)
    add_bench_slip_arguments(bench)
    add_bench_planner_arguments(bench)


# Each `run` flag overrides one scenario field and is checked by that field's own rules.
FLAG_FIELDS = {"gripper": "cell.gripper", "object": "cell.object", "background": "cell.background", "seed": "cell.seed",
               "break_force": "cell.break_force_n", "mass": "cell.object_mass_kg", "force_limit": "grasp.force_limit_n",
               "force_source": "force_source"}


def _scenario(args: argparse.Namespace, name: str | None = None):  # noqa: ANN202
    """The scenario named (default: the one the arguments name, else the default one) with the flags' overrides."""
    from app.run.scenario import DEFAULT_SCENARIO, ScenarioError, check_names, load_scenario, override, scenario_path

    name = name or getattr(args, "scenario", None)
    try:
        path = scenario_path(name) if name else DEFAULT_SCENARIO
        scenario = load_scenario(path)
        for attr, dotted in FLAG_FIELDS.items():
            if getattr(args, attr, None) is not None:
                scenario = override(scenario, dotted, getattr(args, attr), "--" + attr.replace("_", "-"))
        if getattr(args, "gui", False):  # a flag only switches on
            scenario = override(scenario, "cell.gui", True, "--gui")
        if getattr(args, "fault", None):
            scenario = override(scenario, "cell.fault", {"name": args.fault}, "--fault")
        check_names(scenario)
    except ScenarioError as err:
        raise BadInput(str(err)) from None
    return scenario, path.read_text()


def _recording(args: argparse.Namespace, name: str) -> RecordingFile:
    try:
        return reserve(args.record, name, overwrite=args.force)
    except RecordingTargetError as err:
        raise BadInput(str(err)) from None


def _run(args: argparse.Namespace) -> int:
    from app.run.loop import run_scenario

    scenario, text = _scenario(args)
    recording = _recording(args, scenario.name)
    try:
        result = run_scenario(scenario, text, recording.partial, record_as=recording.target,
                              pipelined=not args.sequential)
    except (ValueError, ObjectDataError) as err:  # nothing to grasp in the overhead frame, an object PyBullet
        recording.discard()  # cannot load, or unusable planner weights: nothing worth keeping was recorded
        raise BadInput(str(err) + _limit_hint(scenario)) from None
    except BaseException:  # interrupted (or a crash): the recorder closed the file marked unfinished; keep it
        path = _commit(recording)
        print(f"gripcell: the recording so far is in {path}", file=sys.stderr)
        raise
    result.recording = str(_commit(recording))
    if args.json:
        print(json.dumps(result.to_json()))
    else:
        print(f"{result.outcome}: {result.reason}")
        conf = ", ".join(f"{g} {p:.2f}" for g, p in result.confidence.items())
        print(f"gripper {result.gripper} ({'chosen by the planner' if result.chosen_by == 'planner' else 'as asked'}; "
              f"P(success) {conf}; planned in {result.plan_s:.2f} s); force from {result.force_source}")
        limit = f"limit {result.force_limit_n:.2f} N" if math.isfinite(result.force_limit_n) else "no force limit"
        print(f"peak grip force {result.peak_force_true_n:.2f} N ({limit}), "
              f"sim {result.sim_time_s:.1f} s in {result.wall_time_s:.1f} s wall "
              f"(real-time factor {result.real_time_factor:.2f})")
        if result.slips or result.fault or result.broken:
            broken = f"yes, at {result.broken_at_s:.2f} s" if result.broken else "no"
            print(f"slips answered {result.slips}; sensing fault: {result.fault or 'none'}; broken: {broken}")
        print(f"recording: {result.recording}")
    return EXIT_OK if result.outcome == "success" else EXIT_FAILED


def _limit_hint(scenario) -> str:  # noqa: ANN001 - app.run.scenario.Scenario
    """Where a gripper asked for cannot honour the scenario's force limit, the built-in scenario without one."""
    from app.run.scenario import declared
    from sim_cell.grippers import make_gripper

    asked = scenario.cell.gripper
    if asked not in GRIPPERS or make_gripper(asked).spec.force_floor_n <= declared(scenario).force_limit_n:
        return ""
    return f" (pick-top has no force limit: gripcell run pick-top --gripper {asked})"


def _commit(recording: RecordingFile) -> Path:
    try:
        return recording.commit()
    except RecordingTargetError as err:
        raise BadInput(str(err)) from None


def _inspect(args: argparse.Namespace) -> int:
    from app.run.inspect_rrd import RecordingError, summarise

    if args.file.is_dir():
        return _inspect_folder(args)
    try:
        summary = summarise(args.file)
    except RecordingError as err:
        raise BadInput(str(err)) from None
    print(json.dumps(dataclasses.asdict(summary)) if args.json else summary.text())
    return EXIT_OK


def _inspect_folder(args: argparse.Namespace) -> int:
    """Every recording in a folder (a campaign's recordings/), side by side: one row each, unreadable ones named."""
    from app.run.inspect_rrd import RecordingError, summarise, table_row

    files = sorted(args.file.glob("*.rrd"))
    if not files:
        raise BadInput(f"{args.file}: no .rrd recordings in this folder")
    rows, bad = [], []
    for f in files:
        try:
            rows.append((f.name, summarise(f)))
        except RecordingError as err:
            bad.append(str(err))
    if args.json:
        print(json.dumps({"recordings": {n: dataclasses.asdict(s) for n, s in rows}, "unreadable": bad}))
        return EXIT_OK
    print("| recording | gripper | outcome | sim (s) | peak force (N) | limit (N) | slips | reason |")
    print("|---|---|---|---|---|---|---|---|")
    for name, s in rows:
        print(table_row(name, s))
    for line in bad:
        print(f"unreadable: {line}")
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
    """`gripcell bench loop`: each scenario (the origami default, a fragile grip on the estimate and a top-down pick,
    or the one given) with both cameras and recording on, pipelined and sequential side by side."""
    from app.run.bench import LOOP_SCENARIOS, bench_loop
    from app.run.loop import SECTIONS

    names = [args.scenario] if args.scenario else list(LOOP_SCENARIOS)
    scenarios = [_scenario(args, name) for name in names]
    with tempfile.TemporaryDirectory() as tmp:
        report = bench_loop(scenarios, Path(tmp), sequential_only=args.sequential)
    if args.json:
        print(json.dumps(report))
        return EXIT_OK
    print(f"gripcell bench loop on {report['machine']}: both cameras and recording on; shares of the loop's wall time")
    print(f"{'scenario':<16}{'loop':<12}{'RTF':>6}{'loop/physics':>14}" + "".join(f"{n:>12}" for n in SECTIONS)
          + "  outcome")
    for r in report["runs"]:
        shares = "".join(f"{r['sections'][n] * 100:11.1f}%" for n in SECTIONS)
        same = "  (NOT the sequential run's outcome)" if r.get("same_as_sequential") is False else ""
        print(f"{r['scenario']:<16}{r['loop']:<12}{r['real_time_factor']:6.2f}{r['loop_to_physics']:14.2f}{shares}"
              f"  {r['outcome']}, {r['gripper']} on {r['force_source']}, sim {r['sim_time_s']:.1f} s{same}")
    floors = ", ".join(f"{r['scenario']} {r['two_core_floor']:.2f}" for r in report["runs"] if "two_core_floor" in r)
    print(f"loop/physics at best on two cores (the sequential run's work shared evenly, nothing waiting): {floors}")
    return EXIT_OK
