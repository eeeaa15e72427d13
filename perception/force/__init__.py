"""Grip-force estimation and the registry of force sources."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from perception.force.sources import ForceEstimate, ForceSource, OpenLoopSource, OracleForceSource
from sim_cell.interface import ObjectSpec


@dataclass(frozen=True)
class SourceEntry:
    """How to build a force source for a gripper, and how to check beforehand that it can be."""

    make: Callable[[int, str, ObjectSpec], ForceSource]  # (seed, gripper registry name, the object) -> source
    check: Callable[[str], None] = lambda gripper: None  # raises WeightsError if it cannot be built


def _make_origripnet(seed: int, gripper: str, obj: ObjectSpec) -> ForceSource:  # noqa: ARG001
    from perception.force.origripnet import OriGripNetSource  # torch loads only when it is asked for

    return OriGripNetSource(gripper)


def _check_origripnet(gripper: str) -> None:
    from perception.force.origripnet import load_shipped

    load_shipped(gripper)  # checksums and loads the weights; no export, no session


FORCE_SOURCES: dict[str, SourceEntry] = {
    "oracle": SourceEntry(lambda seed, gripper, obj: OracleForceSource(seed=seed)),
    "origripnet": SourceEntry(_make_origripnet, _check_origripnet),
    "open-loop": SourceEntry(lambda seed, gripper, obj: OpenLoopSource(obj.force_limit_n)),
}

__all__ = ["FORCE_SOURCES", "ForceEstimate", "ForceSource", "check_force_source", "make_force_source"]


def check_force_source(name: str, gripper: str | None = None) -> None:
    """KeyError, naming the known sources, unless `name` is registered; with a gripper, also that
    the source can be built for it (a learned source raises `perception.force.errors.WeightsError`)."""
    if name not in FORCE_SOURCES:
        raise KeyError(f"unknown force source {name!r} (known: {', '.join(sorted(FORCE_SOURCES))})")
    if gripper is not None:
        FORCE_SOURCES[name].check(gripper)


def make_force_source(name: str, seed: int, gripper: str, obj: ObjectSpec) -> ForceSource:
    """A registered force source by name, for the named gripper; KeyError names the known ones.

    A learned source raises `perception.force.errors.WeightsError` if its weights are unusable.
    """
    check_force_source(name)
    return FORCE_SOURCES[name].make(seed, gripper, obj)
