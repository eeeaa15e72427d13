"""A campaign file: the grid of runs (scenario x objects x grippers x force sources x faults x seeds) and one run.

    name: fragile-sources
    scenario: fragile                    # a built-in scenario or a scenario file
    objects: [egg, tomato, set:fragile]  # names, URDFs, or sets: set:fragile, set:eval:30 (random_urdfs 500-699)
    grippers: [origami3]                 # default: the scenario's own
    force_sources: [oracle, origripnet]  # default: the scenario's own
    faults: [none, pressure-bias]        # default: none
    seeds: 3                             # seeds 0 .. 2
    record: false                        # keep each run's recording in OUT/recordings

It is read with the scenario files' reader (bounded, no aliases, no duplicate keys) into `CampaignSpec`, and every
run's scenario goes through the same validation as `gripcell run` before the campaign starts.
"""

from __future__ import annotations

import dataclasses
import itertools
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated

from app.run.scenario import ScenarioError, check_names, from_mapping, load_scenario, override, scenario_path
from app.run.scenario_text import read_mapping
from sim_cell.bounds import Bounds, FileName

Seeds = Annotated[int, Bounds(1, 100_000)]


@dataclass(frozen=True)
class CampaignSpec:
    """What a campaign file declares."""

    name: FileName = "campaign"  # names the report
    scenario: str = "pick-and-place"  # a built-in scenario or a scenario file's path
    objects: tuple[str, ...] = ()  # object names, URDFs or sets (set:fragile, set:eval:N); default the scenario's
    grippers: tuple[str, ...] = ()  # default: the scenario's gripper
    force_sources: tuple[str, ...] = ()  # default: the scenario's force source
    faults: tuple[str, ...] = ("none",)  # sensing faults ("none": a good day)
    seeds: Seeds = 1  # seeds 0 .. seeds - 1 per combination
    record: bool = False  # keep each run's recording (OUT/recordings/<run>.rrd)


@dataclass(frozen=True)
class CampaignRun:
    """One run of a campaign: the scenario and the overrides that make it this run. Its repr is its key."""

    scenario: str
    object: str | None
    gripper: str | None
    force_source: str | None
    fault: str | None
    seed: int
    record_dir: str | None

    @property
    def label(self) -> str:
        parts = [self.object, self.gripper, self.force_source, self.fault, f"seed{self.seed}"]
        return "_".join(str(p).replace("/", "-") for p in parts if p)


def load_campaign(path: Path) -> CampaignSpec:
    """The campaign file; ScenarioError names the file and the field. A relative scenario path is read beside the
    campaign file when it is there (so a campaign and its scenario travel together)."""
    spec = from_mapping(CampaignSpec, read_mapping(path), str(path))
    beside = path.parent / spec.scenario
    if not Path(spec.scenario).is_absolute() and spec.scenario.endswith((".yaml", ".yml", ".toml")) and beside.is_file():
        spec = dataclasses.replace(spec, scenario=str(beside.resolve()))
    return spec


def expand(spec: CampaignSpec, out: Path) -> list[CampaignRun]:
    """Every run of the grid, each checked as `gripcell run` checks its scenario (ScenarioError for the first off)."""
    objects = [o for entry in spec.objects for o in object_set(entry)] or [None]
    grid = itertools.product(objects, spec.grippers or [None], spec.force_sources or [None],
                             [None if f == "none" else f for f in spec.faults], range(spec.seeds))
    record_dir = str(out / "recordings") if spec.record else None
    runs = [CampaignRun(spec.scenario, o, g, s, f, seed, record_dir) for o, g, s, f, seed in grid]
    checked: set[tuple] = set()
    for run in runs:
        if (run.object, run.gripper, run.force_source, run.fault) not in checked:
            check_names(scenario_of(run))
            checked.add((run.object, run.gripper, run.force_source, run.fault))
    return runs


def object_set(entry: str) -> list[str]:
    """An object, or the objects of a set: set:fragile (the fragile suite), set:eval:N (N evaluation URDFs)."""
    from app.planner.data import evaluation_objects
    from sim_cell.objects import FRAGILE_SUITE

    if not entry.startswith("set:"):
        return [entry]
    name, _, count = entry[4:].partition(":")
    if name == "fragile":
        return list(FRAGILE_SUITE)
    if name == "eval" and count.isdigit() and 0 < int(count) <= 200:
        return [o for o in evaluation_objects(int(count)) if not o.startswith("shape-")][: int(count)]
    raise ScenarioError(f"unknown object set {entry!r} (known: set:fragile, set:eval:N with N from 1 to 200)")


def scenario_of(run: CampaignRun):  # noqa: ANN201 - a Scenario
    """The run's scenario: the campaign's scenario file with this run's overrides, validated."""
    scenario = load_scenario(scenario_path(run.scenario))
    for dotted, value in (("cell.object", run.object), ("cell.gripper", run.gripper),
                          ("force_source", run.force_source), ("cell.seed", run.seed)):
        if value is not None:
            scenario = override(scenario, dotted, value, "campaign")
    if run.fault is not None:
        scenario = override(scenario, "cell.fault", {"name": run.fault}, "campaign")
    return scenario


def run_one(run: CampaignRun) -> dict:
    """One run in a fresh cell (on a worker): the run's parameters and its result's figures."""
    from app.run.loop import run_scenario
    from perception.grasp.choice import NothingToGrasp

    scenario = scenario_of(run)
    record = Path(run.record_dir) / f"{run.label}.rrd" if run.record_dir else None
    if record is not None:
        record.parent.mkdir(parents=True, exist_ok=True)
    row = {"object": scenario.cell.object, "gripper_asked": scenario.cell.gripper, "fault_asked": run.fault,
           "seed": run.seed}
    extents: dict = {}
    try:
        result = run_scenario(scenario, "", record, before_plan=lambda c: extents.update(half=c.object.half_extents_m))
    except NothingToGrasp as err:
        return row | {"outcome": "failure", "reason": str(err), "gripper": "none", "force_source": scenario.force_source,
                      "broken": False, "dropped": False, "peak_force_true_n": 0.0, "force_limit_n": None,
                      "category": "?", "sim_time_s": 0.0}
    from app.run.pick_bench import category

    return row | result.to_json() | {"category": category(extents["half"])}  # truth: the category only labels
