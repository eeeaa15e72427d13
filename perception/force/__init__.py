"""Grip-force estimation and the registry of force sources.

A source serves one actuator: the origami's pressure-driven fingers (the load cell for reference,
OriGripNet on the wrist camera, or no sensing at all), the jaws' drive, the bed's wrist sensor.
`make_pipeline` gives the mounted gripper its estimate pipeline, one `update(obs, command)` per tick.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

from perception.force.heads import JawEffortPipeline, WristForcePipeline
from perception.force.observer import ForcePipeline, PipelineConfig
from perception.force.sources import ForceEstimate, ForceSource, OpenLoopSource, OracleForceSource
from sim_cell.interface import Actuator, GripperSpec, Observation


class Pipeline(Protocol):
    """Turns each observation and the command last sent into a `ForceEstimate`."""

    name: str

    def update(self, obs: Observation, command: float) -> ForceEstimate: ...


@dataclass(frozen=True)
class SourceEntry:
    """How to build a force source for a gripper, which actuator it serves, and how to check it beforehand."""

    make: Callable[[int, GripperSpec, float], ForceSource | Pipeline]  # (seed, the mounted gripper, the user's force limit (N))
    serves: Actuator = Actuator.PRESSURE
    whole: bool = False  # it is a whole pipeline (a rigid head's sensors), not a source behind the Kalman filter
    check: Callable[[str], None] = lambda gripper: None  # raises WeightsError if it cannot be built


def _make_origripnet(seed: int, spec: GripperSpec, force_limit_n: float) -> ForceSource:  # noqa: ARG001
    from perception.force.origripnet import OriGripNetSource  # torch loads only when it is asked for

    return OriGripNetSource(spec.name)


def _check_origripnet(gripper: str) -> None:
    from perception.force.origripnet import load_shipped

    load_shipped(gripper)  # checksums and loads the weights; no export, no session


FORCE_SOURCES: dict[str, SourceEntry] = {
    "oracle": SourceEntry(lambda seed, spec, limit: OracleForceSource(seed=seed)),
    "origripnet": SourceEntry(_make_origripnet, check=_check_origripnet),
    "open-loop": SourceEntry(lambda seed, spec, limit: OpenLoopSource(limit)),
    "jaw-effort": SourceEntry(lambda seed, spec, limit: JawEffortPipeline(), Actuator.JAW_FORCE, whole=True),
    "wrist-ft": SourceEntry(lambda seed, spec, limit: WristForcePipeline(head_mass_kg=spec.head_mass_kg),
                            Actuator.VACUUM, whole=True),
}

__all__ = ["FORCE_SOURCES", "ForceEstimate", "ForceSource", "Pipeline", "check_force_source", "make_pipeline",
           "source_for"]


def check_force_source(name: str, gripper: str | None = None) -> None:
    """KeyError, naming the known sources, unless `name` is registered; with a gripper, also that
    the source can be built for it (a learned source raises `perception.force.errors.WeightsError`)."""
    if name not in FORCE_SOURCES:
        raise KeyError(f"unknown force source {name!r} (known: {', '.join(FORCE_SOURCES)})")
    if gripper is not None:
        FORCE_SOURCES[name].check(gripper)


def source_for(name: str, spec: GripperSpec) -> str:
    """The source that runs for the gripper: `name` if it serves the gripper's actuator, else the gripper's own."""
    check_force_source(name)
    return name if FORCE_SOURCES[name].serves is spec.actuator else spec.force_source


def make_pipeline(name: str, seed: int, spec: GripperSpec, dt_s: float, config: PipelineConfig,
                  force_limit_n: float) -> Pipeline:
    """The estimate pipeline of source `name` (see `source_for`) for the mounted gripper.

    A learned source raises `perception.force.errors.WeightsError` if its weights are unusable."""
    entry = FORCE_SOURCES[source_for(name, spec)]
    source = entry.make(seed, spec, force_limit_n)
    return source if entry.whole else ForcePipeline(source, spec, dt_s, config)
