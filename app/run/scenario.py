"""Scenario files (YAML or TOML) loaded into the components' config dataclasses."""

from __future__ import annotations

import dataclasses
import tomllib
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from controllers.grasp import GraspConfig
from perception.force.observer import PipelineConfig
from sim_cell.world import CellConfig

SCENARIO_DIR = Path(__file__).parent.parent / "scenarios"  # app/scenarios: package data the benches read too
DEFAULT_SCENARIO = SCENARIO_DIR / "pick_and_place.yaml"


def scenario_path(name_or_path: str) -> Path:
    """A built-in scenario by name (`fragile`, `pick-and-place`) or a scenario file's path."""
    builtin = SCENARIO_DIR / f"{name_or_path.replace('-', '_')}.yaml"
    return builtin if builtin.is_file() and not Path(name_or_path).is_file() else Path(name_or_path)


class ScenarioError(ValueError):
    """A scenario file that cannot be used; the message names the file and the field."""


@dataclass(frozen=True)
class Scenario:
    """One run: the cell, the grasp task, the force source and the run's limits."""

    name: str = "pick-and-place"  # used in recording names
    force_source: str = "oracle"  # registry name of the force source
    max_sim_time_s: float = 40.0  # the run stops here whatever the state (s)
    place_tolerance_m: float = 0.03  # object centre within this of the goal counts as placed (m)
    settle_after_s: float = 0.5  # physics keeps running this long after the end, to record it (s)
    cell: CellConfig = field(default_factory=CellConfig)
    grasp: GraspConfig = field(default_factory=GraspConfig)
    perception: PipelineConfig = field(default_factory=PipelineConfig)


def load_scenario(path: Path) -> Scenario:
    """Read a YAML or TOML scenario; ScenarioError names the file and the bad field."""
    try:
        text = path.read_text()
    except OSError as err:
        raise ScenarioError(f"{path}: cannot read scenario ({err.strerror})") from None
    try:
        data = tomllib.loads(text) if path.suffix == ".toml" else yaml.safe_load(text)
    except (yaml.YAMLError, tomllib.TOMLDecodeError) as err:
        first = str(err).splitlines()[0]
        raise ScenarioError(f"{path}: not valid {'TOML' if path.suffix == '.toml' else 'YAML'}: {first}") from None
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ScenarioError(f"{path}: expected a mapping of fields at the top level")
    return from_mapping(Scenario, data, f"{path}")


def from_mapping(cls: type, data: dict[str, Any], where: str, prefix: str = "") -> Any:
    """Build dataclass `cls` from a mapping, checking every field's name and type."""
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    kwargs = {}
    for key, value in data.items():
        dotted = f"{prefix}{key}"
        if key not in names:
            raise ScenarioError(f"{where}: unknown field '{dotted}' (expected one of: {', '.join(sorted(names))})")
        kwargs[key] = _convert(hints[key], value, where, dotted)
    try:
        return cls(**kwargs)
    except (KeyError, ValueError) as err:
        raise ScenarioError(f"{where}: field '{prefix.rstrip('.') or cls.__name__}': {err.args[0]}") from None


def _convert(hint: Any, value: Any, where: str, dotted: str) -> Any:
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if dataclasses.is_dataclass(hint):
        if not isinstance(value, dict):
            raise ScenarioError(f"{where}: field '{dotted}': expected a mapping, got {value!r}")
        return from_mapping(hint, value, where, dotted + ".")
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        inner = [a for a in args if a is not type(None)]
        return _convert(inner[0], value, where, dotted)
    if origin is tuple:
        if not isinstance(value, list | tuple):
            raise ScenarioError(f"{where}: field '{dotted}': expected a list, got {value!r}")
        items = args if args[-1] is not Ellipsis else (args[0],) * len(value)
        if len(items) != len(value):
            raise ScenarioError(f"{where}: field '{dotted}': expected {len(items)} values, got {len(value)}")
        return tuple(_convert(a, v, where, f"{dotted}[{i}]") for i, (a, v) in enumerate(zip(items, value)))
    if hint is float and isinstance(value, int | float) and not isinstance(value, bool):
        return float(value)
    if hint in (int, str, bool) and type(value) is hint:
        return value
    raise ScenarioError(f"{where}: field '{dotted}': expected {getattr(hint, '__name__', hint)}, got {value!r}")


def check_names(scenario: Scenario) -> None:
    """Every registry name is looked up before a cell is built, and a learned force source checks its
    weights: ScenarioError with one line for the first that is off."""
    from perception.force import FORCE_SOURCES, check_force_source
    from perception.force.errors import WeightsError
    from sim_cell.grippers import GRIPPERS, make_gripper
    from sim_cell.objects import resolve_object
    from sim_cell.world import background_rgba

    c = scenario.cell
    try:
        if c.gripper != "auto":
            make_gripper(c.gripper)
        background_rgba(c.background)
        check_force_source(scenario.force_source)
        resolve_object(c.object, c.object_scale)
    except KeyError as err:
        raise ScenarioError(err.args[0]) from None
    try:
        for gripper in GRIPPERS if c.gripper == "auto" else (c.gripper,):
            if FORCE_SOURCES[scenario.force_source].serves is make_gripper(gripper).spec.actuator:
                check_force_source(scenario.force_source, gripper)  # a learned source checks its weights here
    except WeightsError as err:
        raise ScenarioError(str(err)) from None


@dataclass(frozen=True)
class Declared:
    """What the object's entry declares, as a user would write it on the fixture's sheet: never measured truth."""

    force_limit_n: float  # the force limit: the scenario's, capped by the object's declared break force (N)
    squeeze_long_side: bool  # squeeze it along its long side (a test object's load-cell axis)


def declared(scenario: Scenario) -> Declared:
    """The scenario's force limit capped by the declared break force (`--break-force`, or the fragile suite's file),
    and the squeeze side a test object declares."""
    from sim_cell.objects import made_fragile, resolve_object

    c = scenario.cell
    entry = made_fragile(resolve_object(c.object, c.object_scale), c.break_force_n)
    limit = scenario.grasp.force_limit_n
    if entry.break_force_n is not None:
        limit = min(limit, entry.force_limit_n)
    return Declared(limit, entry.squeeze_along_x)
