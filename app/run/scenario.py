"""Scenario files (YAML or TOML) loaded into the components' config dataclasses."""

from __future__ import annotations

import dataclasses
import enum
import reprlib
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from app.run.scenario_text import ScenarioError, read_mapping
from controllers.grasp import GraspConfig
from perception.force.observer import PipelineConfig
from perception.grasp.choice import PlannerConfig
from sim_cell.bounds import ANY_FLOAT, FileName, Length, Seconds, SecondsOrZero
from sim_cell.world import CellConfig

SCENARIO_DIR = Path(__file__).parent.parent / "scenarios"  # app/scenarios: package data the benches read too
DEFAULT_SCENARIO = SCENARIO_DIR / "pick_and_place.yaml"


def scenario_path(name_or_path: str) -> Path:
    """A built-in scenario by name (`fragile`, `pick-and-place`) or a scenario file's path."""
    if "\0" in name_or_path or len(name_or_path) > 4096:
        raise ScenarioError(f"not a scenario name or path: {name_or_path[:40]!r}")
    builtin = SCENARIO_DIR / f"{name_or_path.replace('-', '_')}.yaml"
    if "/" not in name_or_path and builtin.is_file() and not Path(name_or_path).is_file():
        return builtin
    if "/" not in name_or_path and Path(name_or_path).suffix not in (".yaml", ".yml", ".toml") \
            and not Path(name_or_path).exists():
        known = ", ".join(sorted(p.stem.replace("_", "-") for p in SCENARIO_DIR.glob("*.yaml")))
        raise ScenarioError(f"unknown scenario {name_or_path[:40]!r} (built in: {known}; or a .yaml or .toml file)")
    return Path(name_or_path)


@dataclass(frozen=True)
class Scenario:
    """One run: the cell, the grasp task, the force source and the run's limits."""

    name: FileName = "pick-and-place"  # used in recording names
    force_source: str = "origripnet"  # registry name of the force source (the load cell, `oracle`, only as a baseline)
    max_sim_time_s: Seconds = 40.0  # the run stops here whatever the state (s)
    place_tolerance_m: Length = 0.03  # object centre within this of the goal counts as placed (m)
    settle_after_s: SecondsOrZero = 0.5  # physics keeps running this long after the end, to record it (s)
    cell: CellConfig = field(default_factory=CellConfig)
    grasp: GraspConfig = field(default_factory=GraspConfig)
    perception: PipelineConfig = field(default_factory=PipelineConfig)
    planner: PlannerConfig = field(default_factory=PlannerConfig)


def load_scenario(path: Path) -> Scenario:
    """Read a YAML or TOML scenario; ScenarioError names the file, the bad field, its value and the allowed range."""
    return from_mapping(Scenario, read_mapping(path), f"{path}")


def override(scenario: Scenario, dotted: str, value: Any, flag: str) -> Scenario:
    """The scenario with one field replaced by a command-line value, checked by the same rules as the file's."""
    return _replace_at(scenario, dotted.split("."), value, flag, "")


def _replace_at(obj: Any, names: list[str], value: Any, flag: str, prefix: str) -> Any:
    name, hint = names[0], typing.get_type_hints(type(obj), include_extras=True)[names[0]]
    if len(names) == 1:
        new = _convert(hint, value, flag, prefix + name)
    else:
        new = _replace_at(getattr(obj, name), names[1:], value, flag, f"{prefix}{name}.")
    try:
        return dataclasses.replace(obj, **{name: new})
    except (KeyError, ValueError) as err:
        raise ScenarioError(f"{flag}: {err.args[0]}") from None


def from_mapping(cls: type, data: dict[str, Any], where: str, prefix: str = "") -> Any:
    """Build dataclass `cls` from a mapping, checking every field's name, type and range."""
    hints = typing.get_type_hints(cls, include_extras=True)
    names = {f.name for f in dataclasses.fields(cls)}
    kwargs = {}
    for key, value in data.items():
        dotted = f"{prefix}{key}"
        if key not in names:
            raise ScenarioError(f"{where}: unknown field '{dotted[:80]}' (expected one of: {', '.join(sorted(names))})")
        kwargs[key] = _convert(hints[key], value, where, dotted)
    try:
        return cls(**kwargs)
    except (KeyError, ValueError) as err:
        raise ScenarioError(f"{where}: field '{prefix.rstrip('.') or cls.__name__}': {err.args[0]}") from None


def _convert(hint: Any, value: Any, where: str, dotted: str) -> Any:
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin is typing.Annotated:  # the field's own range replaces the default one of a float
        number = args[0] is float and isinstance(value, int | float) and not isinstance(value, bool)
        return _checked(float(value) if number else _convert(args[0], value, where, dotted), args[1], where, dotted)
    if dataclasses.is_dataclass(hint):
        if not isinstance(value, dict):
            raise ScenarioError(f"{where}: field '{dotted}': expected a mapping, got {_short(value)}")
        return from_mapping(hint, value, where, dotted + ".")
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        inner = [a for a in args if a is not type(None)]
        return _convert(inner[0], value, where, dotted)
    if origin is tuple:
        if not isinstance(value, list | tuple):
            raise ScenarioError(f"{where}: field '{dotted}': expected a list, got {_short(value)}")
        items = args if args[-1] is not Ellipsis else (args[0],) * len(value)
        if len(items) != len(value):
            raise ScenarioError(f"{where}: field '{dotted}': expected {len(items)} values, got {len(value)}")
        return tuple(_convert(a, v, where, f"{dotted}[{i}]") for i, (a, v) in enumerate(zip(items, value)))
    if isinstance(hint, type) and issubclass(hint, enum.Enum):
        names = [m.value for m in hint]
        if value not in names:
            raise ScenarioError(f"{where}: field '{dotted}': got {_short(value)}, expected one of {', '.join(names)}")
        return hint(value)
    if hint is float and isinstance(value, int | float) and not isinstance(value, bool):
        return _checked(float(value), ANY_FLOAT, where, dotted)
    if hint in (int, str, bool) and type(value) is hint:
        return value
    raise ScenarioError(f"{where}: field '{dotted}': expected {getattr(hint, '__name__', hint)}, got {_short(value)}")


def _checked(value: Any, rule: Any, where: str, dotted: str) -> Any:
    if not rule.admits(value):
        raise ScenarioError(f"{where}: field '{dotted}': got {_short(value)}, expected {rule.text()}")
    return value


def _short(value: Any) -> str:
    """A value as one short line, however long or deep it is (a YAML alias bomb prints as a few characters)."""
    short = reprlib.Repr()
    short.maxstring = short.maxother = 40
    short.maxlist = short.maxtuple = short.maxdict = 4
    short.maxlevel = 2
    return short.repr(value)


def check_names(scenario: Scenario) -> None:
    """Every registry name is looked up before a cell is built, and a learned force source checks its
    weights: ScenarioError with one line for the first that is off."""
    from perception.force import check_force_source, source_for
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
        odef = resolve_object(c.object, c.object_scale)
    except KeyError as err:
        raise ScenarioError(err.args[0]) from None
    if c.object_scale != 1.0 and odef.category != "urdf":
        raise ScenarioError(f"cell.object_scale {c.object_scale:g} applies only to URDF objects, not to {c.object!r}")
    try:
        for gripper in GRIPPERS if c.gripper == "auto" else (c.gripper,):  # the source that will run (a gripper
            # it does not serve runs its own, a learned one too) checks its weights here, before the run starts
            check_force_source(source_for(scenario.force_source, make_gripper(gripper).spec), gripper)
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
