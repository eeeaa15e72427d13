"""Deformable objects the grippers squeeze from the side and lift: each material of the poke station
(sim_cell/objects/deformable.yaml) built at a grip's size, a rigid core with sprung columns on its two faces normal
to x (sim_cell/deformable.py, `GripBody`). Their springs act every physics step through the object's stepper."""

from __future__ import annotations

from typing import Any

from sim_cell.deformable import MATERIALS, GripBody, Material, build_grip_body
from sim_cell.objects.catalog import ObjectDef

PREFIX = "soft-"  # a soft object's name: the prefix and its material's
FRICTION = 0.4  # lateral friction of every link: a finger pad (2.5) grips it at 1.0; a finger tip on the step
# between a pressed row and the next drags that row in by friction, which the load cell (normal forces) does not see


def _soft_def(m: Material) -> ObjectDef:
    def build(pb: Any) -> int:
        return build_grip_body(pb, m)

    def stepper(pb: Any, body: int) -> GripBody:
        return GripBody(pb, body, m)

    # squeezed past its limit it is crushed (the cell shows it crushed and the run reports it): a declared break force,
    # so that a scenario's force limit is capped by it as a fragile object's is
    limit = m.grip.force_limit_n  # where its face bottoms out (the poke station's block has its own)
    return ObjectDef(f"{PREFIX}{m.name}", "deformable", build, force_limit_n=limit, break_force_n=limit,
                     friction=FRICTION, squeeze_along_x=True, stepper=stepper)


def soft_objects() -> dict[str, ObjectDef]:
    """Every material with a grip block as a registered object, in the data file's order."""
    return {f"{PREFIX}{m.name}": _soft_def(m) for m in MATERIALS.values() if m.grip is not None}
