"""From the cell's overhead RGB-D frame to one grasp plan: every gripper scored, the most confident eligible one chosen.

    overhead frame -> object mask and points (planner.prepare)
                   -> per gripper: top-down heads rank rectangles (the learned rankers, calibrated);
                      the origami's side grasp is measured on the object's points (a geometric rule)
                   -> eligible: fits the opening, and its force control honours the user's force limit
                   -> the most confident eligible gripper's plan

Nothing here reads the simulator: the plan comes from the frame, the gripper specs and the user's inputs.
"""

from __future__ import annotations

import enum
import time
from dataclasses import dataclass, field

import numpy as np

from perception.grasp import planner
from perception.grasp.clearance import jaw_fit
from perception.grasp.features import OBJECT_MIN_HEIGHT_M
from perception.grasp.rect import GraspRect
from sim_cell.interface import Approach, CameraFrame, GraspPlan, GripperSpec

BED_PRESS_BELOW_TABLE_M = 0.006  # the bed presses down until its pins beside the object meet the table and give this much
BED_TOP_CLEARANCE_M = 0.002  # ... or the pins over the object reach their travel, this short of it (m)
BED_TABLE_MARGIN_M = 0.003  # ... and the pins beside it end at least this far above or below the table (m): at 0.2 mm
# (the small brick of the shapes) the prediction counted every pin (27.5 N), the press read 13.7 N
JAW_RECTS = 12  # the jaws try this many of their best rectangles for one the open plates straddle ...
JAW_RECTS_WIDE = 48  # ... and, when none does, this many: on an object wider than their opening the straddles (a
# rim, a lip) rank lower; 3 of 40 evaluation poses were ruled out at 12 that the trial cell's jaws held
JAW_CONFIDENCE_SLACK = 0.05  # ... and of those that fit, take the least lever among those this close to the best P
SIDE_GRASP_ABOVE_CENTRE = 0.25  # the side grasp sits this fraction of the half height above the centre: below the
# contacts the weight hangs (stable), as the origami loop has always gripped
SIDE_MIN_TCP_M = 0.02  # the fingertips clear the table (m)
SIDE_FIT_MARGIN_M = 0.012  # the opening must exceed the object's width by this much for a sure fit (m)
SIDE_RULE_MAX_P = 0.5  # the fit rule is not calibrated on tried grasps as the rankers are: it never claims more
# than this, so the jaws win the choice wherever they fit (calibrated on pick and place through the one loop:
# 0.78 on average) and the origami takes what they cannot, ahead of the bed (0.33, whatever its score)
SIDE_TOP_PERCENTILE = 98.0  # the object's top: this percentile of its heights (the frame's noise aside)
AVOID_RADIUS_M = 0.015  # a grasp this near one that failed (centres, m) ...
AVOID_YAW_RAD = 0.35  # ... and this near its squeeze axis (rad) is the same grasp: not tried again


class GraspAt(enum.Enum):
    """Where a top-down head grasps."""

    BEST = "best"  # the learned ranker's best rectangle (the product)
    CENTROID = "centroid"  # the seed's baseline: the object's centroid, no orientation (`gripcell eval planner`)


@dataclass(frozen=True)
class PlannerConfig:
    """The planner's part of a scenario."""

    grasp_at: GraspAt = GraspAt.BEST  # the top-down heads' grasp: the ranker's best, or the seed's centroid baseline


@dataclass(frozen=True)
class PlanOptions:
    """What the user tells the planner (scenario fields), never what the simulator knows."""

    force_limit_n: float | None = None  # the grip-force limit the user gives (N); None: none given
    squeeze_long_side: bool = False  # the side grasp squeezes the long side (a test object's load-cell axis)
    max_object_height_m: float = 0.25  # nothing higher is the object: the arm and the head at home are (m)
    avoid: tuple[GraspPlan, ...] = ()  # grasps that failed on this object: plan away from them
    grasp_at: GraspAt = GraspAt.BEST  # the ranker's best rectangles, or the centroid baseline's one


@dataclass(frozen=True)
class Candidate:
    """One gripper's best grasp in the frame and whether it may be used."""

    gripper: str
    plan: GraspPlan | None
    confidence: float  # P(success) of its best grasp: calibrated for the learned heads, a fit rule for the origami
    eligible: bool
    why: str  # why it was ruled in or out
    rects: list[tuple[GraspRect, float]] = field(default_factory=list)  # its top rectangles and scores, for drawing
    score: float | None = None  # the ranker's raw score of its plan (what the calibration refits); None: no ranker
    rect: GraspRect | None = None  # the rectangle its plan grasps (None: no rectangle, the side grasp)


@dataclass(frozen=True)
class Choice:
    """The chosen plan and every candidate's verdict."""

    plan: GraspPlan
    candidates: dict[str, Candidate]
    plan_s: float  # wall time of the planning (s)


class NothingToGrasp(ValueError):
    """No eligible gripper found a grasp in the frame; the message says why for each."""


def plan(frame: CameraFrame, specs: dict[str, GripperSpec], models: dict, options: PlanOptions) -> Choice:
    """Score every gripper of `specs` on the frame and choose; NothingToGrasp when none can take the object.

    models: the rankers (perception.grasp.weights.load_weights) of the top-down heads among `specs`."""
    start = time.perf_counter()
    scene = planner.prepare(frame, planner.TABLE_RGB, max_height_m=options.max_object_height_m)
    if not scene.mask.any():
        raise NothingToGrasp("no object in the overhead image")
    candidates = {name: _candidate(scene, spec, models.get(name), options) for name, spec in specs.items()}
    usable = [c for c in candidates.values() if c.eligible and c.plan is not None]
    if not usable and len(candidates) == 1 and next(iter(candidates.values())).plan is not None:
        usable = list(candidates.values())  # the user's one gripper: the state machine fails it with its reason
    if not usable:
        raise NothingToGrasp("no gripper can take it: " + "; ".join(f"{c.gripper}: {c.why}" for c in candidates.values()))
    best = max(usable, key=lambda c: c.confidence)
    return Choice(best.plan, candidates, time.perf_counter() - start)


def _candidate(scene: planner.Scene, spec: GripperSpec, model, options: PlanOptions) -> Candidate:  # noqa: ANN001
    limit = options.force_limit_n if options.force_limit_n is not None and np.isfinite(options.force_limit_n) else None
    if limit is not None and spec.force_floor_n > limit:
        return Candidate(spec.name, None, 0.0, False, f"ruled out: the force limit is {limit:.2f} N and its force "
                         f"control honours limits from {spec.force_floor_n:.1f} N")
    if spec.approach is Approach.SIDE:
        return _side_candidate(scene, spec, options)
    rects = _rects(scene, spec, model, options)
    if not rects:
        return Candidate(spec.name, None, 0.0, False, "ruled out: no rectangle on the object")
    planned = _top_plans(scene, rects[:JAW_RECTS], spec, options, model)
    if not planned and len(rects) > JAW_RECTS:
        planned = _top_plans(scene, rects[JAW_RECTS:], spec, options, model)
    else:
        rects = rects[:JAW_RECTS]
    scored = [(p, s, r) for p, s, r in planned if not any(_same_grasp(p, q) for q in options.avoid)]
    if not scored:
        why = (f"the open jaws straddle none of its {len(rects)} best rectangles" if not planned else
               "every grasp of its best rectangles that fits was tried and failed")
        return Candidate(spec.name, None, 0.0, False, f"ruled out: {why}", rects)
    best, score, rect = _least_torque(scene, scored) if spec.fingers else scored[0]
    why = f"in: best rectangle P(success) {best.confidence:.2f}" + (f", force limit {limit:.2f} N" if limit else "")
    return Candidate(spec.name, best, best.confidence, True, why, rects, score, rect)


def _top_plans(scene: planner.Scene, rects: list[tuple[GraspRect, float]], spec: GripperSpec, options: PlanOptions,
               model) -> list[tuple[GraspPlan, float, GraspRect]]:  # noqa: ANN001
    """The plans of the rectangles a head can take, best first, each with its score and rectangle."""
    pixel_m = planner.metres_per_px_at(scene, scene.pixels.points[..., 2]) if not spec.fingers else None  # the bed's
    plans = ((_top_plan(scene, r, spec, options, float(model.confidence(s)), pixel_m), s, r) for r, s in rects)
    return [(p, s, r) for p, s, r in plans if p is not None]


def _rects(scene: planner.Scene, spec: GripperSpec, model, options: PlanOptions) -> list[tuple[GraspRect, float]]:  # noqa: ANN001
    """A top-down head's rectangles to plan on, best first, with the ranker's scores."""
    if options.grasp_at is GraspAt.CENTROID:
        rect = planner.centroid_rect(scene.mask, spec.name)
        if rect is None:
            return []
        return [(rect, float(planner.LinearScorer(scene.features, model.weights, model.bias).score([rect])[0]))]
    ranked = planner.rank(scene, spec.name, model, top=JAW_RECTS_WIDE if spec.fingers else 5)
    return list(zip(ranked.rects, (float(s) for s in ranked.scores)))


def _same_grasp(a: GraspPlan, b: GraspPlan) -> bool:
    """Two plans at nearly the same centre and squeeze axis (the axis taken modulo half a turn)."""
    turn = abs((a.yaw_rad - b.yaw_rad + np.pi / 2) % np.pi - np.pi / 2)
    return bool(np.hypot(a.x_m - b.x_m, a.y_m - b.y_m) < AVOID_RADIUS_M and turn < AVOID_YAW_RAD)


def _least_torque(scene: planner.Scene, plans: list[tuple[GraspPlan, float, GraspRect]]
                  ) -> tuple[GraspPlan, float, GraspRect]:
    """Among the jaws' plans nearly as likely as the best, the one whose squeeze axis passes nearest the object's
    centre as seen from above (the centre of mass's proxy): two plates hold an object on a line, and its weight's
    lever about that line swung held objects round until they met the table on the way down."""
    xy = scene.pixels.points[scene.mask][:, :2].mean(axis=0)
    near = [t for t in plans if t[0].confidence >= plans[0][0].confidence - JAW_CONFIDENCE_SLACK]

    def lever(plan: tuple[GraspPlan, float, GraspRect]) -> float:
        p = plan[0]
        return abs(float(np.dot(xy - (p.x_m, p.y_m), (-np.sin(p.yaw_rad), np.cos(p.yaw_rad)))))
    return min(near, key=lever)


def _top_plan(scene: planner.Scene, rect: GraspRect, spec: GripperSpec, options: PlanOptions,
              confidence: float, pixel_m: np.ndarray | None = None) -> GraspPlan | None:
    """A top-down head's plan on one rectangle; None when the open jaws would come down on the object.

    pixel_m: (H, W) each pixel's footprint on its surface (m), for the bed's press (None for the jaws)."""
    grasp = planner.to_grasp(scene, rect, spec.name, head_width_m=spec.opening_m,
                             max_height_m=options.max_object_height_m)
    if not spec.fingers:  # the bed presses onto whatever is under it
        z = bed_grasp_z(spec, grasp.top_z_m)
        points = scene.pixels.points
        press = bed_press_n(points, pixel_m, (grasp.x_m, grasp.y_m), grasp.yaw_rad, z, spec)
        return GraspPlan(spec.name, grasp.x_m, grasp.y_m, grasp.yaw_rad, z, grasp.top_z_m, 0.0, confidence, press)
    z = scene.pixels.points[..., 2]
    solid = scene.mask | ((z > OBJECT_MIN_HEIGHT_M) & (z < options.max_object_height_m))
    fit = jaw_fit(scene.pixels.points, solid, (grasp.x_m, grasp.y_m), grasp.yaw_rad, spec, planner.metres_per_px(scene))
    if fit is None:
        return None
    return GraspPlan(spec.name, fit.x_m, fit.y_m, grasp.yaw_rad, fit.edge_z_m + spec.head_depth_m, fit.top_z_m,
                     fit.span_m, confidence)


def bed_grasp_z(spec: GripperSpec, top_z_m: float) -> float:
    """Tool-frame height (m) at the bottom of the bed's press, from the object's top under it: the bed presses
    until its pins meet the table beside the object, or those on it reach their travel. Where the travel leaves
    the hanging pins' tips within BED_TABLE_MARGIN_M of the table, which of them meet it is a matter of
    millimetres the depth image does not resolve: the press then stops short, the tips that far above it."""
    tip_z = max(-BED_PRESS_BELOW_TABLE_M, top_z_m - spec.press_travel_m + BED_TOP_CLEARANCE_M)  # a hanging pin's
    # lowest point at the press's bottom, the table at 0
    return spec.head_depth_m + (BED_TABLE_MARGIN_M if abs(tip_z) < BED_TABLE_MARGIN_M else tip_z)


def bed_press_n(points: np.ndarray, pixel_m: np.ndarray, xy_m: tuple[float, float], yaw_rad: float,
                grasp_z_m: float, spec: GripperSpec) -> float:
    """What the bed's wrist sensor reads (N) at the bottom of its press at grasp_z_m: each pin that a surface under
    it reaches at that height pushes with its spring and its weight, the others hang free.

    points: (H, W, 3) world points of the overhead frame (m); pixel_m: (H, W) each pixel's footprint on its surface
    (m): a pixel is a patch of surface, which meets a pin's tip where any of it lies under the tip; the bed centred
    on xy_m, its rows turned by yaw_rad. Sampled at the pixels' centres alone, the edges under-counted the pins
    by about 9 %."""
    bed = spec.pin_bed
    if bed is None:
        return 0.0
    offsets = (np.arange(bed.pins) - (bed.pins - 1) / 2) * bed.pitch_m
    u, v = (a.ravel() for a in np.meshgrid(offsets, offsets))
    c, s = np.cos(yaw_rad), np.sin(yaw_rad)
    pins = np.stack([xy_m[0] + c * u - s * v, xy_m[1] + s * u + c * v], axis=1)  # (pins^2, 2)
    flat, half = points.reshape(-1, 3), pixel_m.reshape(-1) / 2
    reach = (np.abs(offsets).max() + bed.tip_radius_m) * np.sqrt(2) + half.max()
    near = (np.abs(flat[:, 0] - xy_m[0]) <= reach) & (np.abs(flat[:, 1] - xy_m[1]) <= reach)
    flat, half = flat[near], half[near]
    # the patch's nearest part to the pin's axis, and the round tip's height there (only where the tip reaches)
    r = np.sqrt((flat[None, :, 0] - pins[:, None, 0]) ** 2 + (flat[None, :, 1] - pins[:, None, 1]) ** 2) - half[None, :]
    pin, pixel = np.nonzero(r < bed.tip_radius_m)
    r = np.maximum(r[pin, pixel], 0.0)
    tip_z = grasp_z_m - spec.head_depth_m  # a hanging pin's lowest point at the press's bottom
    surface = tip_z + bed.tip_radius_m - np.sqrt(np.maximum(bed.tip_radius_m**2 - r**2, 0.0))
    touching = np.zeros(len(pins), bool)
    touching[pin[flat[pixel, 2] > surface]] = True
    return float(bed.push_n * touching.sum())


def _side_candidate(scene: planner.Scene, spec: GripperSpec, options: PlanOptions) -> Candidate:
    """The origami's side grasp: squeeze across the object's narrow (or long) axis, at a height from the depth."""
    points = scene.pixels.points[scene.mask]
    xy = points[:, :2]
    centre = xy.mean(axis=0)
    cov = np.cov((xy - centre).T)
    evals, evecs = np.linalg.eigh(cov)  # ascending: evecs[:, 0] is the narrow axis
    axis = evecs[:, 1] if options.squeeze_long_side else evecs[:, 0]
    across = np.array([-axis[1], axis[0]])
    along_s, across_s = (xy - centre) @ axis, (xy - centre) @ across
    pixel = planner.metres_per_px(scene)
    width = float(along_s.max() - along_s.min()) + pixel  # a pixel's footprint on either side
    mid = centre + axis * (along_s.max() + along_s.min()) / 2 + across * (across_s.max() + across_s.min()) / 2
    top = float(np.percentile(points[:, 2], SIDE_TOP_PERCENTILE))
    half = top / 2
    z = max(half + SIDE_GRASP_ABOVE_CENTRE * half, SIDE_MIN_TCP_M)
    fit = spec.opening_m - width
    confidence = SIDE_RULE_MAX_P / (1.0 + np.exp(-(fit - SIDE_FIT_MARGIN_M) / 0.004))
    yaw = float(np.arctan2(axis[1], axis[0]))
    plan_ = GraspPlan(spec.name, float(mid[0]), float(mid[1]), yaw, z, top, width, float(confidence))
    if fit <= 0:
        return Candidate(spec.name, plan_, float(confidence), False,
                         f"ruled out: {width * 100:.1f} cm wide, its opening is {spec.opening_m * 100:.1f} cm")
    return Candidate(spec.name, plan_, float(confidence), True,
                     f"in: {width * 100:.1f} cm wide in its {spec.opening_m * 100:.1f} cm opening (fit rule P {confidence:.2f})")
