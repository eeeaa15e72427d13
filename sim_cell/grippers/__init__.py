"""The gripper registry: one dict, one place."""

from __future__ import annotations

from collections.abc import Callable

from sim_cell.grippers.base import Gripper
from sim_cell.grippers.origami import OrigamiDesign, OrigamiGripper

GRIPPERS: dict[str, Callable[[], Gripper]] = {
    "origami3": lambda: OrigamiGripper(OrigamiDesign(name="origami3", joints=3, link_length_m=0.026)),
    "origami2": lambda: OrigamiGripper(OrigamiDesign(name="origami2", joints=2, link_length_m=0.039)),
}


def make_gripper(name: str) -> Gripper:
    """Build a registered gripper by name; KeyError names the known ones."""
    if name not in GRIPPERS:
        raise KeyError(f"unknown gripper {name!r} (known: {', '.join(sorted(GRIPPERS))})")
    return GRIPPERS[name]()
