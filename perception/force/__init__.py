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
from perception.force.observer import ForcePipeline, Fusion, PipelineConfig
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
    serves: tuple[Actuator, ...] = (Actuator.PRESSURE,)  # the actuators whose grips it estimates
    whole: tuple[Actuator, ...] = ()  # ... of which it is a whole pipeline (a rigid head's sensors), not a source
    # behind the Kalman filter
    check: Callable[[str], None] = lambda gripper: None  # raises WeightsError if it cannot be built
    fusion: Callable[[str], Fusion] = lambda gripper: Fusion()  # what the Kalman filter fuses of it, for a gripper


def _origripnet(name: str) -> Callable[[int, GripperSpec, float], ForceSource]:
    """OriGripNet on the wrist frames, under a source's registry name."""

    def make(seed: int, spec: GripperSpec, force_limit_n: float) -> ForceSource:  # noqa: ARG001
        from perception.force.origripnet import OriGripNetSource  # onnxruntime loads only when it is asked for

        return OriGripNetSource(spec.name, name=name)

    return make


def _check_origripnet(gripper: str) -> None:
    from perception.force.origripnet import load_shipped

    load_shipped(gripper)  # checksums and loads the weights; no export, no session


def _physics(network: bool) -> Callable[[str], Fusion]:
    """The physics estimate fused (with the network's, or alone), with the shipped joint network's error model."""

    def fusion(gripper: str) -> Fusion:
        from perception.force.origripnet import physics_noise

        return Fusion(network=network, physics=True, noise=physics_noise(gripper))

    return fusion


def _lstm(seed: int, spec: GripperSpec, force_limit_n: float) -> ForceSource | Pipeline:  # noqa: ARG001
    """The LSTM source for the mounted gripper: the bed's press pipeline around it, or the source alone."""
    from perception.force.lstm.source import LSTMSource

    source = LSTMSource(spec.name)
    if spec.actuator is Actuator.VACUUM:  # its press read from the images; the carried load from the wrist as before
        return WristForcePipeline(head_mass_kg=spec.head_mass_kg, press=source)
    return source


def _check_lstm(gripper: str) -> None:
    from perception.force.lstm.runtime import load_weights, shipped_path

    load_weights(shipped_path(gripper))  # raises WeightsError naming what is wrong


FORCE_SOURCES: dict[str, SourceEntry] = {
    "oracle": SourceEntry(lambda seed, spec, limit: OracleForceSource(seed=seed)),
    "origripnet": SourceEntry(_origripnet("origripnet"), check=_check_origripnet),
    # OriGripNet and the joints' deflection through the spring law, two measurements of one Kalman filter
    "fused": SourceEntry(_origripnet("fused"), check=_check_origripnet, fusion=_physics(network=True)),
    # the deflection alone (the joint network still finds the joints in the wrist image)
    "physics": SourceEntry(_origripnet("physics"), check=_check_origripnet, fusion=_physics(network=False)),
    "open-loop": SourceEntry(lambda seed, spec, limit: OpenLoopSource(limit)),
    "jaw-effort": SourceEntry(lambda seed, spec, limit: JawEffortPipeline(), (Actuator.JAW_FORCE,),
                              whole=(Actuator.JAW_FORCE,)),
    "wrist-ft": SourceEntry(lambda seed, spec, limit: WristForcePipeline(head_mass_kg=spec.head_mass_kg),
                            (Actuator.VACUUM,), whole=(Actuator.VACUUM,)),
    # seed 002's image-sequence LSTM on the wrist frames: the origami's grip on a deformable object (behind the
    # Kalman filter), the bed's press in place of the wrist sensor's reading
    "lstm": SourceEntry(_lstm, (Actuator.PRESSURE, Actuator.VACUUM), whole=(Actuator.VACUUM,), check=_check_lstm),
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
    return name if spec.actuator in FORCE_SOURCES[name].serves else spec.force_source


def make_pipeline(name: str, seed: int, spec: GripperSpec, dt_s: float, config: PipelineConfig,
                  force_limit_n: float) -> Pipeline:
    """The estimate pipeline of source `name` (see `source_for`) for the mounted gripper.

    A learned source raises `perception.force.errors.WeightsError` if its weights are unusable."""
    entry = FORCE_SOURCES[source_for(name, spec)]
    source = entry.make(seed, spec, force_limit_n)
    return source if spec.actuator in entry.whole else ForcePipeline(source, spec, dt_s, config, entry.fusion(spec.name))
