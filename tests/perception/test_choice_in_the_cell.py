"""The choice on the cell's own overhead frames: what the planner makes of objects of the evaluation set."""

from __future__ import annotations

import numpy as np

from perception.grasp.choice import JAW_RECTS, PlanOptions, plan
from perception.grasp.weights import load_weights
from sim_cell.grippers import make_gripper
from sim_cell.world import CellConfig, SimCell

WIDE = "random_urdfs/571/571.urdf"  # 13.5 x 13.4 cm and 4 cm high: wider than the jaws' 8.5 cm opening


def _frame(gripper: str, name: str, seed: int):  # noqa: ANN202 - a CameraFrame
    with SimCell(CellConfig(gripper=gripper, object=name, seed=seed, object_drop=True, object_xy_m=(0.55, 0.0))) as cell:
        return cell.observe(wrist=False, overhead=True).overhead


def test_the_jaws_look_further_down_their_ranking_on_an_object_wider_than_their_opening() -> None:
    spec = make_gripper("parallel").spec
    choice = plan(_frame("parallel", WIDE, 10_000), {"parallel": spec}, load_weights(("parallel",)),
                  PlanOptions(force_limit_n=float("inf")))
    cand = choice.candidates["parallel"]
    assert cand.eligible, cand.why
    # none of the best JAW_RECTS rectangles let the open plates come down beside the object: the plan is on one
    # further down, which the trial cell's jaws held at this pose (and the loop's, at the evaluation's hold)
    ranked = [(r.cx, r.cy, r.angle_rad) for r, _score in cand.rects]
    assert ranked.index((cand.rect.cx, cand.rect.cy, cand.rect.angle_rad)) >= JAW_RECTS
    assert cand.plan.width_m < spec.opening_m


def test_the_beds_predicted_press_is_every_pin_on_a_low_object_and_fewer_on_a_tall_one() -> None:
    spec = make_gripper("jamming").spec
    full = spec.pin_bed.pins**2 * spec.pin_bed.push_n
    models = load_weights(("jamming",))
    low = plan(_frame("jamming", WIDE, 10_000), {"jamming": spec}, models, PlanOptions()).plan  # 4 cm high
    tall = plan(_frame("jamming", "random_urdfs/556/556.urdf", 10_000), {"jamming": spec}, models, PlanOptions()).plan
    assert low.press_n > 0.9 * full  # its pins meet it or the table beside it
    # 14 cm high: the press ends on the travel of the pins over its highest part; the loop's press there read 9.5 N
    # at the bottom (a fixed 25 N target, before this prediction) and the prediction is 8.8 N
    assert 0.25 * full < tall.press_n < 0.45 * full
    assert np.isfinite(tall.grasp_z_m)
