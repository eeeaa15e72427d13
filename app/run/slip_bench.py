"""`gripcell bench slip`: slips induced in the cell against slips each gripper's own signals saw.

For each gripper, a pick is run with a pull on the held object once it is lifted (sim_cell/disturbance.py) and
once without, over several seeds. Each gripper gets a pull sized to its grip (the jaws and the bed hold far more
than the origami fingers). A slip is induced when the truth says the object moved against the gripper by more than
SLIP_INDUCED_M within a second of the pull; it is seen when the controller reported a slip in that second (and
answered it: the grip target raised, or already at its top). A pull that tears the object out may be seen as a drop
instead (the controller ends the carry with "object lost"); the report counts both. A run without a pull that reports
a slip while the object did not sink in the grip (truth: 2 mm down against the tool) is a false alarm; one where it did
(a weak grip that let go by itself) is counted apart.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys

import numpy as np

from app.campaign.commands import engine_from
from app.campaign.engine import run_pool
from app.errors import EXIT_OK, BadInput
from app.machine import machine
from app.verbs import int_in, number_in

CASES = (("origami3", "pick-and-place", 4.0), ("parallel", "pick-and-place", 5.0), ("jamming", "pick-top", 40.0))
# (gripper, scenario, pull (N) for PULL_S)
PULL_S = 0.05  # how long each pull lasts (s)
SLIP_INDUCED_M = 0.002  # the object moved this far against the gripper (truth): the pull made it slip (m)


def _one(job: tuple[str, str, int, float, float]) -> dict:
    """One pick, pulled (force > 0) or not (in a worker process)."""
    from app.run.loop import run_scenario
    from app.run.scenario import load_scenario, scenario_path
    from sim_cell.disturbance import PullConfig

    gripper, scenario_name, seed, force_n, duration_s = job
    base = load_scenario(scenario_path(scenario_name))
    pull = PullConfig(force_n=force_n, duration_s=duration_s) if force_n > 0 else None
    cell = dataclasses.replace(base.cell, gripper=gripper, seed=seed, pull=pull)
    r = run_scenario(dataclasses.replace(base, cell=cell), "", None)
    from app.run.judge import PULL_WINDOW_S

    slips = [e for e in r.events if e[1] == "slip"]
    after = [e for e in slips if r.pulled_at_s is not None and r.pulled_at_s <= e[0] <= r.pulled_at_s + PULL_WINDOW_S]
    return {"gripper": gripper, "seed": seed, "pulled": r.pulled_at_s is not None, "pull_n": force_n,
            "slipped_m": r.slipped_m, "induced": r.slipped_m is not None and r.slipped_m > SLIP_INDUCED_M,
            "slips": len(slips), "seen": bool(after), "lost_seen": r.reason.startswith("object lost during"),
            "answered": bool(after) and any(
                "raised to" in e[2] or "already at" in e[2] for e in after),
            "sank_in_grip_m": r.sank_in_grip_m,
            "really_slipped": r.sank_in_grip_m is not None and r.sank_in_grip_m > SLIP_INDUCED_M,
            "outcome": r.outcome, "reason": r.reason, "dropped": r.dropped}


def summary(runs: list[dict]) -> dict:
    out = {}
    for g in dict.fromkeys(r["gripper"] for r in runs):
        pulled = [r for r in runs if r["gripper"] == g and r["pull_n"] > 0]
        induced = [r for r in pulled if r["induced"]]
        quiet = [r for r in runs if r["gripper"] == g and r["pull_n"] == 0]
        out[g] = {"pull_n": pulled[0]["pull_n"] if pulled else float("nan"), "pulls_asked": len(pulled),
                  "slips_induced": len(induced),
                  "slips_seen": int(sum(r["seen"] for r in induced)), "answered": int(sum(r["answered"] for r in induced)),
                  "seen_or_lost": int(sum(r["seen"] or r.get("lost_seen", False) for r in induced)),
                  "success_pulled": float(np.mean([r["outcome"] == "success" for r in pulled])) if pulled else float("nan"),
                  "quiet_runs": len(quiet), "quiet_slipped": int(sum(r["really_slipped"] for r in quiet)),
                  "quiet_reporting": int(sum(r["slips"] > 0 for r in quiet)),
                  # a report in a quiet run where the object did not sink in the grip (truth) is a false alarm
                  "false_alarms": int(sum(r["slips"] > 0 and not r["really_slipped"] for r in quiet)),
                  "quiet_missed": int(sum(r["slips"] == 0 and r["really_slipped"] for r in quiet)),  # sank unseen
                  "success_quiet": float(np.mean([r["outcome"] == "success" for r in quiet])) if quiet else float("nan")}
    return out


def markdown(s: dict, header: str) -> str:
    lines = [f"# Slips induced against slips seen\n\n{header}\n",
             "| gripper | pull | pulls | slips induced | seen | answered | seen as a slip or a drop | success, pulled "
             "| runs without a pull | ... sank 2 mm anyway | ... reporting a slip | false alarms | sank unreported "
             "| success, no pull |", "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for g, v in s.items():
        lines.append(f"| {g} | {v['pull_n']:.0f} N | {v['pulls_asked']} | {v['slips_induced']} | {v['slips_seen']} | "
                     f"{v['answered']} | {v['seen_or_lost']} | "
                     f"{100 * v['success_pulled']:.0f} % | {v['quiet_runs']} | {v['quiet_slipped']} | "
                     f"{v['quiet_reporting']} | {v['false_alarms']} | {v['quiet_missed']} | "
                     f"{100 * v['success_quiet']:.0f} % |")
    return "\n".join(lines) + "\n"


def bench_slip_command(args: argparse.Namespace) -> int:
    """`gripcell bench slip`: pulled and quiet picks per gripper, slips seen against slips induced."""
    from pathlib import Path

    args.out = args.out or Path("results/slip")
    if args.runs < 1 or args.workers < 1 or (args.pull is not None and not args.pull > 0):
        raise BadInput("--runs and --workers must be 1 or more, --pull positive")
    jobs = [(g, sc, seed, force, PULL_S) for g, sc, pull in CASES for seed in range(args.runs)
            for force in (args.pull or pull, 0.0)]
    runs = run_pool(_one, jobs, engine_from(args),
                    lambda r: f"{r['gripper']} seed {r['seed']} {'pulled' if r['pull_n'] else 'quiet'}: "
                              f"{'seen' if r['seen'] else '-'} {r['outcome']}")
    s = summary(runs)
    pulls = f" --pull {args.pull}" if args.pull else ""
    header = (f"`gripcell bench slip --runs {args.runs}{pulls}` (each pull for {PULL_S} s; a slip is induced when the "
              f"object moved {1000 * SLIP_INDUCED_M:.0f} mm against the gripper) on {machine()}")
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "slip.json").write_text(json.dumps({"header": header, "summary": s, "runs": runs}, indent=1))
    (args.out / "slip.md").write_text(markdown(s, header))
    print(json.dumps(s) if args.json else markdown(s, header), file=sys.stdout)
    return EXIT_OK


def add_bench_slip_arguments(bench: argparse.ArgumentParser) -> None:
    bench.add_argument("--runs", type=int_in(1, 1000), default=10, help="slip: pulled runs per gripper (and as many without)")
    bench.add_argument("--pull", type=number_in(0, 1e4, True), default=None,
                       help="slip: the pull on the held object (N, for 0.05 s); default: each gripper's own")
