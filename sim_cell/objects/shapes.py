"""The cell's own shapes for the grasp planner: the seed's hard cases, in train and evaluation sizes.

An L and a T with 13 cm arms (centroid off the object or on a thin part; larger than the 7.65 cm
jamming head, as the seed's big objects are), a charger with a 22 cm cable lying in an arc (an
articulated chain: the centroid lands on the cable, and lifting the cable leaves the plug on the
table), a plate and a pen (flat), V-shaped tongs with 11 cm legs on a sprung hinge (deformable:
the legs bend under the jamming gripper's press), and a brick (small: easy).
Each family comes in three training sizes and one evaluation size that training never sees.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from typing import Any

from sim_cell.objects.catalog import ObjectDef, Shape, _compound

TRAIN_SIZES = (0.85, 1.0, 1.15)  # scale factors of the training variants
EVAL_SIZE = 1.07  # the evaluation variant: between the training sizes, never trained on
SHAPE_RGBA = [0.85, 0.35, 0.1, 1]  # the cell's rigid shapes and plastic plates
METAL_RGBA = [0.55, 0.57, 0.6, 1]  # aluminium and steel plates
CABLE_BEND_RAD = 0.15  # the cable lies in an arc (per joint): its pixels' centroid is off the cable


def _l_shape(s: float) -> list[Shape]:
    arm, t, h = 0.13 * s, 0.022 * s, 0.022
    return [Shape("box", (arm / 2, t / 2, h / 2), (arm / 2 - t / 2, 0, 0)),
            Shape("box", (t / 2, arm / 2 - t / 2, h / 2), (0, arm / 2, 0))]


def _t_shape(s: float) -> list[Shape]:
    bar, t, h = 0.13 * s, 0.022 * s, 0.022
    return [Shape("box", (bar / 2, t / 2, h / 2)), Shape("box", (t / 2, bar / 2 - t / 2, h / 2), (0, bar / 2, 0))]


def _plate(s: float) -> list[Shape]:
    return [Shape("box", (0.045 * s, 0.03 * s, 0.003))]


def _pen(s: float) -> list[Shape]:
    return [Shape("box", (0.07 * s, 0.0045, 0.0045))]


def _brick(s: float) -> list[Shape]:
    return [Shape("box", (0.02 * s, 0.015 * s, 0.02 * s))]


RIGID: dict[str, tuple[Callable[[float], list[Shape]], float]] = {  # family: shapes at a scale, mass (kg)
    "L": (_l_shape, 0.12),
    "T": (_t_shape, 0.12),
    "plate": (_plate, 0.05),
    "pen": (_pen, 0.02),
    "brick": (_brick, 0.08),
}


def _chain(pb: Any, s: float, kind: str) -> int:
    """An articulated body: 'cable' (a charger with a 14-link cable) or 'tongs' (two legs on a sprung hinge)."""
    if kind == "cable":
        base_half, link_half, links, mass = (0.018 * s, 0.014 * s, 0.012), (0.008 * s, 0.0035, 0.0035), 14, 0.002
        base_mass = 0.07
    else:
        base_half, link_half, links, mass = (0.006, 0.006, 0.008), (0.11 * s / 2, 0.006, 0.008), 2, 0.03
        base_mass = 0.01
    base_col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=base_half)
    base_vis = pb.createVisualShape(pb.GEOM_BOX, halfExtents=base_half, rgbaColor=(0.2, 0.2, 0.22, 1))
    col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=link_half, collisionFramePosition=(link_half[0], 0, 0))
    vis = pb.createVisualShape(pb.GEOM_BOX, halfExtents=link_half, visualFramePosition=(link_half[0], 0, 0),
                               rgbaColor=(0.1, 0.1, 0.1, 1) if kind == "cable" else (0.75, 0.75, 0.8, 1))
    if kind == "cable":
        positions = [(base_half[0], 0, -base_half[2] + link_half[2])] + [(2 * link_half[0], 0, 0)] * (links - 1)
        parents = list(range(links))
        orns = [(0, 0, 0, 1)] * links
    else:  # two legs from the hinge, 40 deg apart
        positions = [(0, 0, 0), (0, 0, 0)]
        parents = [0, 0]
        orns = [pb.getQuaternionFromEuler((0, 0, 0.35)), pb.getQuaternionFromEuler((0, 0, -0.35))]
    body = pb.createMultiBody(
        baseMass=base_mass, baseCollisionShapeIndex=base_col, baseVisualShapeIndex=base_vis,
        linkMasses=[mass] * links, linkCollisionShapeIndices=[col] * links, linkVisualShapeIndices=[vis] * links,
        linkPositions=positions, linkOrientations=orns, linkInertialFramePositions=[(link_half[0], 0, 0)] * links,
        linkInertialFrameOrientations=[(0, 0, 0, 1)] * links, linkParentIndices=parents,
        linkJointTypes=[pb.JOINT_REVOLUTE] * links, linkJointAxis=[(0, 0, 1)] * links,
    )
    # joint friction as a weak spring-damper: a cable that keeps its curve, tongs that give under a press
    stiffness = 0.002 if kind == "cable" else 0.05
    bend = CABLE_BEND_RAD if kind == "cable" else 0.0
    for j in range(links):
        pb.resetJointState(body, j, bend)
        pb.setJointMotorControl2(body, j, pb.POSITION_CONTROL, targetPosition=bend, force=stiffness, positionGain=0.1)
        pb.changeDynamics(body, j, lateralFriction=1.0)
    return body


def _rigid_def(family: str, scale: float, name: str) -> ObjectDef:
    shapes_at, mass = RIGID[family]
    shapes = shapes_at(scale)
    return ObjectDef(name, "shape", lambda pb: _compound(pb, shapes, mass, SHAPE_RGBA))


def _chain_def(kind: str, scale: float, name: str) -> ObjectDef:
    return ObjectDef(name, "shape-deformable", lambda pb: _chain(pb, scale, kind))


FLAT_MATERIALS = {"plastic": 1200.0, "aluminium": 2700.0, "steel": 7850.0}  # density (kg/m^3)
FLAT_NAME = re.compile(r"flat-(\d+(?:\.\d+)?)x(\d+(?:\.\d+)?)x(\d+(?:\.\d+)?)(?:-([a-z]+))?")
FLAT_MIN_MM, FLAT_MAX_MM = 1.0, 300.0


def flat_name(length_mm: float, width_mm: float, thickness_mm: float, material: str = "plastic") -> str:
    """The object name of a plate (the inverse of `flat_plate`)."""
    suffix = "" if material == "plastic" else f"-{material}"
    return f"flat-{length_mm:g}x{width_mm:g}x{thickness_mm:g}{suffix}"


def flat_plate(name: str) -> ObjectDef | None:
    """`flat-LxWxT[-MATERIAL]` (mm): a plate of that length, width and thickness, plastic unless it names
    aluminium or steel: the flat objects' sweep. None for other names; ValueError for a size that is not
    between 1 and 300 mm or an unknown material."""
    match = FLAT_NAME.fullmatch(name)
    if not match:
        return None
    dims = [float(v) for v in match.groups()[:3]]
    material = match.group(4) or "plastic"
    if not all(FLAT_MIN_MM <= v <= FLAT_MAX_MM for v in dims):
        raise ValueError(f"{name}: plate sizes must be {FLAT_MIN_MM:g} to {FLAT_MAX_MM:g} mm")
    if material not in FLAT_MATERIALS:
        raise ValueError(f"{name}: unknown material {material!r}, one of {', '.join(FLAT_MATERIALS)}")
    half = tuple(v / 2000.0 for v in dims)
    mass = FLAT_MATERIALS[material] * 8 * half[0] * half[1] * half[2]
    rgba = SHAPE_RGBA if material == "plastic" else METAL_RGBA
    return ObjectDef(name, "shape", lambda pb: _compound(pb, [Shape("box", half)], mass, rgba))


def cell_shapes(split: str) -> dict[str, ObjectDef]:
    """The planner's own shapes: 'train' (three sizes per family) or 'eval' (one unseen size per family)."""
    sizes = TRAIN_SIZES if split == "train" else (EVAL_SIZE,)
    out = {}
    for k, scale in enumerate(sizes):
        suffix = f"{k}" if split == "train" else "eval"
        for family in RIGID:
            name = f"shape-{family}-{suffix}"
            out[name] = _rigid_def(family, scale, name)
        for kind in ("cable", "tongs"):
            name = f"shape-{kind}-{suffix}"
            out[name] = _chain_def(kind, scale, name)
    return out
