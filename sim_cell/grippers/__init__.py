"""The gripper registry: one dict, one place. Every list of gripper names comes from here."""

from __future__ import annotations

from collections.abc import Callable

from sim_cell.grippers.base import Gripper
from sim_cell.grippers.heads import JammingGripper, ParallelGripper
from sim_cell.grippers.origami import OrigamiDesign, OrigamiGripper

GRIPPERS: dict[str, Callable[[], Gripper]] = {
    "origami3": lambda: OrigamiGripper(OrigamiDesign(name="origami3", joints=3, link_length_m=0.026)),
    "origami2": lambda: OrigamiGripper(OrigamiDesign(name="origami2", joints=2, link_length_m=0.039)),
    "jamming": JammingGripper,
    "parallel": ParallelGripper,
}


def make_gripper(name: str) -> Gripper:
    """Build a registered gripper by name; KeyError names the known ones."""
    if name not in GRIPPERS:
        raise KeyError(f"unknown gripper {name!r} (known: {', '.join(GRIPPERS)}, or auto)")
    return GRIPPERS[name]()


def gripper_specs() -> dict[str, object]:
    """Every registered gripper's spec, by name (what the choice among grippers reads)."""
    return {name: make().spec for name, make in GRIPPERS.items()}
