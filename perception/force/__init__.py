"""Grip-force estimation and the registry of force sources."""

from __future__ import annotations

from collections.abc import Callable

from perception.force.sources import ForceEstimate, ForceSource, OracleForceSource

FORCE_SOURCES: dict[str, Callable[[int], ForceSource]] = {
    "oracle": lambda seed: OracleForceSource(seed=seed),
}

__all__ = ["FORCE_SOURCES", "ForceEstimate", "ForceSource", "check_force_source", "make_force_source"]


def check_force_source(name: str) -> None:
    """KeyError, naming the known sources, unless `name` is registered (nothing is built)."""
    if name not in FORCE_SOURCES:
        raise KeyError(f"unknown force source {name!r} (known: {', '.join(sorted(FORCE_SOURCES))})")


def make_force_source(name: str, seed: int) -> ForceSource:
    """A registered force source by name; KeyError names the known ones."""
    check_force_source(name)
    return FORCE_SOURCES[name](seed)
