"""The object registry and the lookup of a name or a URDF path."""

from __future__ import annotations

import dataclasses

from sim_cell.objects.catalog import OBJECTS, TEST_ENDS, TEST_LENGTHS_MM, ObjectDef, urdf_builder
from sim_cell.objects.shapes import cell_shapes, flat_plate
from sim_cell.objects.soft import soft_objects
from sim_cell.objects.urdf_file import check_urdf, find_urdf

__all__ = ["DEFORMABLE_SUITE", "FRAGILE_SUITE", "HELD_OUT_FRAGILE", "OBJECTS", "TEST_ENDS", "TEST_LENGTHS_MM", "ObjectDef",
           "made_fragile", "resolve_object"]

OBJECTS.update(cell_shapes("train"))
OBJECTS.update(cell_shapes("eval"))
OBJECTS.update(soft_objects())
DEFORMABLE_SUITE: tuple[str, ...] = tuple(n for n, o in OBJECTS.items() if o.category == "deformable")  # the soft
# objects the grippers squeeze and lift (sim_cell/objects/soft.py)
FRAGILE_SUITE: tuple[str, ...] = tuple(n for n, o in OBJECTS.items() if o.category == "fragile")  # easy to hard
HELD_OUT_FRAGILE: tuple[str, ...] = tuple(n for n, o in OBJECTS.items() if o.category == "fragile-held-out")  # the
# held-out suite (fragile_held_out.yaml), easy to hard: only judged on


def resolve_object(name_or_path: str, urdf_scale: float = 1.0) -> ObjectDef:
    """A registered object by name, a plate `flat-LxWxT[-MATERIAL]` (mm), or any URDF by path (absolute, relative, or
    in pybullet_data) loaded at `urdf_scale`.

    Raises KeyError with a one-line message for anything else.
    """
    if name_or_path in OBJECTS:
        return OBJECTS[name_or_path]
    try:
        plate = flat_plate(name_or_path)
    except ValueError as err:
        raise KeyError(str(err)) from None
    if plate is not None:
        return plate
    urdf = find_urdf(name_or_path)
    if urdf is not None:
        try:
            check_urdf(urdf)
        except ValueError as err:
            raise KeyError(str(err)) from None
        return ObjectDef(name_or_path, "urdf", urdf_builder(urdf, urdf_scale), friction=None)
    if name_or_path.endswith(".urdf"):
        raise KeyError(f"object URDF not found: {name_or_path[:200]} (looked here and in pybullet_data)")
    known = ", ".join(sorted(OBJECTS))
    raise KeyError(f"unknown object {name_or_path[:80]!r}: give a URDF path or short name (random_urdfs/602, "
                   f"soccerball), a plate flat-LxWxT[-MATERIAL] (mm) or one of {known}")


def made_fragile(odef: ObjectDef, break_force_n: float | None) -> ObjectDef:
    """The object made fragile at break_force_n (N), which also becomes its force limit; None keeps it as it is."""
    if break_force_n is None:
        return odef
    if not break_force_n > 0:
        raise ValueError(f"break force must be positive, got {break_force_n} N")
    return dataclasses.replace(odef, break_force_n=break_force_n, force_limit_n=break_force_n)
