"""Grip-force estimation and the registry of force sources."""

from __future__ import annotations

from collections.abc import Callable

from perception.force.sources import ForceEstimate, ForceSource, OracleForceSource


def _origripnet(seed: int, gripper: str) -> ForceSource:
    from perception.force.origripnet import OriGripNetSource  # torch loads only when it is asked for

    return OriGripNetSource(gripper)


# name -> factory(seed, gripper registry name)
FORCE_SOURCES: dict[str, Callable[[int, str], ForceSource]] = {
    "oracle": lambda seed, gripper: OracleForceSource(seed=seed),
    "origripnet": _origripnet,
}

__all__ = ["FORCE_SOURCES", "ForceEstimate", "ForceSource", "check_force_source", "make_force_source"]


def check_force_source(name: str) -> None:
    """KeyError, naming the known sources, unless `name` is registered (nothing is built)."""
    if name not in FORCE_SOURCES:
        raise KeyError(f"unknown force source {name!r} (known: {', '.join(sorted(FORCE_SOURCES))})")


def make_force_source(name: str, seed: int, gripper: str) -> ForceSource:
    """A registered force source by name, for the named gripper; KeyError names the known ones.

    A learned source raises `perception.force.weights.WeightsError` if its weights are unusable.
    """
    check_force_source(name)
    return FORCE_SOURCES[name](seed, gripper)
