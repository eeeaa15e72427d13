"""Object definitions: the seed's reconfigurable test object, its unseen objects, any URDF.

Each object is built by a function that takes the PyBullet client and returns a body id.
The test object follows seed 000, Fig. 2B: a load-cell core with Flat or Round end
modules and a length module of 1, 10, 15, 20, 30 or 40 mm along the squeeze axis.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import yaml

from sim_cell.errors import ObjectDataError

TEST_LENGTHS_MM = (1, 10, 15, 20, 30, 40)
TEST_ENDS = ("flat", "round")
_CORE_WIDTH_M = 0.03  # load-cell core along the squeeze axis (m)
_DEPTH_M = 0.03  # across the squeeze axis (m)
_HEIGHT_M = 0.04  # (m)

FRAGILE_FILE = Path(os.environ.get("GRIPCELL_FRAGILE_FILE", Path(__file__).parent / "fragile.yaml"))  # tests override
HELD_OUT_FRAGILE_FILE = Path(__file__).parent / "fragile_held_out.yaml"  # never collected, trained or tuned on

Builder = Callable[[Any], int]  # pybullet client -> body id


class Stepper(Protocol):
    """What an object does of itself every physics step (a deformable object's springs)."""

    def on_step(self, h_s: float) -> None:
        """Act for the next physics step of h_s (s)."""


StepperFactory = Callable[[Any, int], Stepper]  # pybullet client, the body its builder made -> that body's stepper


@dataclass(frozen=True)
class ObjectDef:
    """A placeable object: how to build it and what the fixture knows of it."""

    name: str
    category: str  # "test", "unseen", "fragile", "deformable" or "urdf"
    build: Builder  # body at the origin in its resting frame
    force_limit_n: float = 5.0  # grip force it tolerates (N)
    break_force_n: float | None = None  # None: never breaks
    friction: float | None = 1.0  # lateral friction to set; None keeps the file's own
    rolling_friction: float = 0.0  # PyBullet rolling friction (m): keeps a ball where the fixture put it
    squeeze_along_x: bool = False  # grip along the body's x axis (the test object's load-cell axis);
    # otherwise along the narrower horizontal side of its bounding box
    stepper: StepperFactory | None = None  # the per-physics-step hook of an object that acts of itself, made for the
    # body `build` returned (a deformable object's springs); None: a passive body


@dataclass(frozen=True)
class Shape:
    """One primitive of a compound body, in the body frame."""

    geom: str  # "box", "cylinder" (axis z) or "sphere"
    size: tuple[float, ...]  # box: half extents; cylinder: (radius, length); sphere: (radius,)
    pos: tuple[float, float, float] = (0.0, 0.0, 0.0)
    yaw: float = 0.0  # rotation about z (rad)


def _compound(pb: Any, shapes: list[Shape], mass: float, rgba: list[float]) -> int:
    """One rigid body made of primitive shapes."""
    kinds = {"box": pb.GEOM_BOX, "cylinder": pb.GEOM_CYLINDER, "sphere": pb.GEOM_SPHERE}
    types = [kinds[s.geom] for s in shapes]
    radii = [s.size[0] if s.geom != "box" else 0.0 for s in shapes]
    halves = [s.size if s.geom == "box" else (0.0, 0.0, 0.0) for s in shapes]
    lengths = [s.size[1] if s.geom == "cylinder" else 0.0 for s in shapes]
    poses = [s.pos for s in shapes]
    orns = [pb.getQuaternionFromEuler((0, 0, s.yaw)) for s in shapes]
    col = pb.createCollisionShapeArray(
        shapeTypes=types, radii=radii, halfExtents=halves, lengths=lengths,
        collisionFramePositions=poses, collisionFrameOrientations=orns,
    )
    vis = pb.createVisualShapeArray(
        shapeTypes=types, radii=radii, halfExtents=halves, lengths=lengths,
        rgbaColors=[rgba] * len(shapes), visualFramePositions=poses, visualFrameOrientations=orns,
    )
    return pb.createMultiBody(baseMass=mass, baseCollisionShapeIndex=col, baseVisualShapeIndex=vis)


def _test_object(end: str, length_mm: int) -> Builder:
    width = _CORE_WIDTH_M + length_mm / 1000.0

    def build(pb: Any) -> int:
        h = _HEIGHT_M / 2
        if end == "flat":
            shapes = [Shape("box", (width / 2, _DEPTH_M / 2, h))]
        else:
            r = _DEPTH_M / 2
            off = max(width / 2 - r, 0.0)
            shapes = [
                Shape("box", (max(off, 0.001), r, h)),
                Shape("cylinder", (r, _HEIGHT_M), (off, 0.0, 0.0)),
                Shape("cylinder", (r, _HEIGHT_M), (-off, 0.0, 0.0)),
            ]
        return _compound(pb, shapes, 0.06, [0.95, 0.55, 0.15, 1])

    return build


def _cylinder(pb: Any) -> int:
    return _compound(pb, [Shape("cylinder", (0.025, 0.07))], 0.07, [0.2, 0.7, 0.9, 1])


def _sphere(pb: Any) -> int:
    return _compound(pb, [Shape("sphere", (0.028,))], 0.06, [0.9, 0.3, 0.6, 1])


def _cup_shapes(radius: float, height: float, wall: float = 0.005, staves: int = 10) -> list[Shape]:
    """A thin-walled cup: wall staves on a ring and a base disc (createVisualShapeArray crashes past about 16 shapes)."""
    half_w = radius * np.tan(np.pi / staves) + 0.0005
    shapes = [Shape("cylinder", (radius, 0.006), (0.0, 0.0, -height / 2 + 0.003))]
    for i in range(staves):
        a = 2 * np.pi * i / staves
        pos = ((radius - wall / 2) * np.cos(a), (radius - wall / 2) * np.sin(a), 0.0)
        shapes.append(Shape("box", (wall / 2, half_w, height / 2), pos, a))
    return shapes


def _cup(pb: Any) -> int:
    return _compound(pb, _cup_shapes(0.03, 0.07), 0.05, [0.95, 0.95, 0.8, 1])


_FRAGILE_SHAPES: dict[str, Callable[[list[float]], list[Shape]]] = {
    "sphere": lambda s: [Shape("sphere", (s[0],))],
    "box": lambda s: [Shape("box", (s[0], s[1], s[2]))],
    "cylinder": lambda s: [Shape("cylinder", (s[0], s[1]))],
    "cup": lambda s: _cup_shapes(s[0], s[1]),
}
_FRAGILE_FIELDS = {"name": str, "shape": str, "size": list, "mass_kg": float, "friction": float,
                   "break_force_n": float, "rgba": list}


def _fragile_def(entry: dict, where: str, category: str = "fragile") -> ObjectDef:
    """One fragile object from its data-file entry; ValueError names the entry and the field."""
    if not isinstance(entry, dict) or set(entry) != set(_FRAGILE_FIELDS):
        raise ObjectDataError(f"{where}: expected the fields {', '.join(_FRAGILE_FIELDS)}")
    for key, kind in _FRAGILE_FIELDS.items():
        value = entry[key]
        if not (isinstance(value, kind) or (kind is float and isinstance(value, int) and not isinstance(value, bool))):
            raise ObjectDataError(f"{where}: field '{key}': expected {kind.__name__}, got {value!r}")
    if entry["shape"] not in _FRAGILE_SHAPES:
        raise ObjectDataError(f"{where}: field 'shape': expected one of {', '.join(_FRAGILE_SHAPES)}")
    shapes = _FRAGILE_SHAPES[entry["shape"]]([float(v) for v in entry["size"]])
    mass, rgba, limit = float(entry["mass_kg"]), [float(v) for v in entry["rgba"]], float(entry["break_force_n"])
    return ObjectDef(
        entry["name"], category, lambda pb: _compound(pb, shapes, mass, rgba), force_limit_n=limit,
        break_force_n=limit, friction=float(entry["friction"]),
        rolling_friction=0.003 if entry["shape"] == "sphere" else 0.0,
    )


def load_fragile(path: Path = FRAGILE_FILE, category: str = "fragile") -> dict[str, ObjectDef]:
    """A fragile suite from its data file, in the file's order (easy to hard), under a category."""
    try:
        data = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as err:
        raise ObjectDataError(f"{path}: cannot read the fragile suite ({str(err).splitlines()[0]})") from None
    if not isinstance(data, dict) or not isinstance(data.get("objects"), list):
        raise ObjectDataError(f"{path}: expected a mapping with a list 'objects'")
    objects = [_fragile_def(e, f"{path}: objects[{i}]", category) for i, e in enumerate(data["objects"])]
    return {o.name: o for o in objects}


def urdf_builder(path: Path, scale: float = 1.0) -> Builder:
    """A builder that loads any URDF (pybullet_data's mug, random_urdfs/NNN, ...) at a global scale."""

    def build(pb: Any) -> int:
        return pb.loadURDF(str(path), globalScaling=scale)

    return build


def _catalog() -> dict[str, ObjectDef]:
    objects = {}
    for end in TEST_ENDS:
        for length in TEST_LENGTHS_MM:
            name = f"test-{end}-{length}"
            objects[name] = ObjectDef(name, "test", _test_object(end, length), squeeze_along_x=True)
    objects["cylinder"] = ObjectDef("cylinder", "unseen", _cylinder)
    objects["sphere"] = ObjectDef("sphere", "unseen", _sphere, rolling_friction=0.003)
    objects["cup"] = ObjectDef("cup", "unseen", _cup)
    objects.update(load_fragile())
    held_out = load_fragile(HELD_OUT_FRAGILE_FILE, "fragile-held-out")
    if set(held_out) & set(objects):
        raise ObjectDataError(f"{HELD_OUT_FRAGILE_FILE}: names also in the catalogue: {', '.join(set(held_out) & set(objects))}")
    objects.update(held_out)
    return objects


OBJECTS: dict[str, ObjectDef] = _catalog()
