"""The search space, the centroid baseline and the gripper choice."""

from __future__ import annotations

import numpy as np
import pytest

from perception.grasp.planner import ANGLES_RAD, GRIPPER_RECTS, Ranked, candidates, centroid_rect, choose


def _l_mask() -> np.ndarray:
    mask = np.zeros((64, 64), bool)
    mask[10:50, 10:18] = True  # the upright arm
    mask[42:50, 10:50] = True  # the foot
    return mask


def test_centroid_of_an_l_falls_off_the_object():
    rect = centroid_rect(_l_mask(), "jamming")
    assert not _l_mask()[int(round(rect.cy)), int(round(rect.cx))]  # the seed's failure mode
    assert rect.angle_rad == 0.0  # the baseline predicts no orientation


def test_candidates_cover_the_object_at_every_angle_and_size():
    mask = _l_mask()
    for gripper in ("jamming", "parallel"):
        rects = candidates(mask, gripper)
        assert all(mask[int(r.cy), int(r.cx)] for r in rects)
        assert {round(r.angle_rad, 6) for r in rects} == {round(a, 6) for a in ANGLES_RAD}
        assert {(r.width_px, r.height_px) for r in rects} == set(GRIPPER_RECTS[gripper])
        centres = {(r.cx, r.cy) for r in rects}
        assert len(rects) == len(centres) * len(ANGLES_RAD) * len(GRIPPER_RECTS[gripper])
    assert candidates(np.zeros((8, 8), bool), "jamming") == []


def test_choice_takes_the_more_confident_gripper_and_refuses_an_empty_view():
    a = Ranked("jamming", [object()], np.array([1.0]), 0.4, 0.1)
    b = Ranked("parallel", [object()], np.array([0.2]), 0.7, 0.1)
    assert choose([a, b]).gripper == "parallel"  # confidence, not raw score: the scales differ per gripper
    with pytest.raises(ValueError, match="no object"):
        choose([Ranked("jamming", [], np.zeros(0), 0.0, 0.0)])


def test_smoothing_averages_the_nine_neighbours_of_the_same_angle_and_size():
    from perception.grasp.planner import smoothed

    mask = np.zeros((40, 40), bool)
    mask[10:30, 12:20] = True
    rects = candidates(mask, "jamming")
    scores = np.random.default_rng(0).normal(size=len(rects))
    out = smoothed(np.array([[r.cx, r.cy] for r in rects]), scores, mask.shape, len(GRIPPER_RECTS["jamming"]))
    i = next(k for k, r in enumerate(rects) if (r.cx, r.cy) == (15, 21))
    same = [k for k, r in enumerate(rects) if abs(r.cx - 15) <= 3 and abs(r.cy - 21) <= 3
            and r.angle_rad == rects[i].angle_rad and r.width_px == rects[i].width_px]
    assert len(same) == 9 and out[i] == pytest.approx(scores[same].mean())
    corner = next(k for k, r in enumerate(rects) if (r.cx, r.cy) == (12, 12))  # 5 of its 9 cells are off the object
    near = [k for k, r in enumerate(rects) if abs(r.cx - 12) <= 3 and abs(r.cy - 12) <= 3
            and r.angle_rad == rects[corner].angle_rad and r.width_px == rects[corner].width_px]
    assert len(near) == 4 and out[corner] == pytest.approx((scores[near].sum() + 5 * scores.min()) / 9)


def test_background_subtraction_keeps_a_cable_two_pixels_wide_and_drops_specks():
    from perception.grasp.planner import object_mask
    from sim_cell.interface import CameraFrame, Pose

    table = (237, 237, 237)
    rgb = np.full((64, 64, 3), table, np.uint8)
    points = np.zeros((64, 64, 3))
    rgb[20:30, 10:22] = (40, 40, 45)  # the plug
    points[20:30, 10:22, 2] = 0.024
    rgb[24:26, 22:60] = (20, 20, 20)  # its cable: 2 px wide, 7 mm tall
    points[24:26, 22:60, 2] = 0.007
    rgb[50, 50] = (0, 0, 0)  # a speck elsewhere
    frame = CameraFrame(rgb, np.full((64, 64), 0.6, np.float32), 0.0, Pose((0, 0, 0.6), (0, 0, 0, 1)), np.eye(3))
    mask = object_mask(frame, points, table)
    assert mask[20:30, 10:22].all() and mask[24:26, 22:60].all()  # the whole charger, cable included
    assert not mask[50, 50] and mask.sum() == 10 * 12 + 2 * 38
    ys, xs = np.nonzero(mask)
    assert xs.mean() > 22  # the pixels' centroid lies out on the cable, not on the plug
