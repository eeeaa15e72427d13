"""The jaws' clearance on the depth image: where the open plates can come down without landing on the object."""

from __future__ import annotations

import numpy as np

from perception.grasp.clearance import SIDE_ROOM_M, jaw_fit
from sim_cell.grippers import make_gripper

PIXEL_M = 0.002
SPEC = make_gripper("parallel").spec


def _table(boxes: list[tuple[float, float, float, float, float]]) -> tuple[np.ndarray, np.ndarray]:
    """World points of a 20 x 20 cm patch of table at PIXEL_M with boxes (x0, x1, y0, y1, height) on it."""
    xs = np.arange(-0.1, 0.1, PIXEL_M)
    x, y = np.meshgrid(xs, xs)
    z = np.zeros_like(x)
    for x0, x1, y0, y1, h in boxes:
        z[(x >= x0) & (x <= x1) & (y >= y0) & (y <= y1)] = h
    points = np.stack([x, y, z], axis=-1)
    return points, z > 0.003


def test_a_bar_narrower_than_the_opening_fits_recentred_and_low() -> None:
    points, solid = _table([(0.005, 0.045, -0.05, 0.05, 0.03)])  # a 4 cm bar, 3 cm high, right of the centre
    fit = jaw_fit(points, solid, (0.0, 0.0), 0.0, SPEC, PIXEL_M)  # squeeze along x, centred 2.5 cm off the bar
    assert fit is not None
    assert abs(fit.x_m - 0.025) < 2 * PIXEL_M  # re-centred on the bar
    assert abs(fit.span_m - 0.04) < 2 * PIXEL_M
    assert fit.edge_z_m < 0.01  # the plates reach near its foot
    assert abs(fit.top_z_m - 0.03) < 1e-6


def test_an_object_wider_than_the_opening_less_the_room_is_refused() -> None:
    wide = SPEC.opening_m - SIDE_ROOM_M  # fits the opening, but not with room on both sides
    points, solid = _table([(-wide / 2, wide / 2, -0.01, 0.01, 0.03)])
    assert jaw_fit(points, solid, (0.0, 0.0), 0.0, SPEC, PIXEL_M) is None
    assert jaw_fit(points, solid, (0.0, 0.0), np.pi / 2, SPEC, PIXEL_M) is not None  # across it, 2 cm: fine


def test_a_plate_over_a_lower_shelf_grips_above_it_and_a_tall_neighbour_under_the_palm_refuses() -> None:
    # a 3 cm block, 6 cm high, on a 9 cm plate 1 cm high: the plates must stay above the plate
    points, solid = _table([(-0.045, 0.045, -0.02, 0.02, 0.01), (-0.015, 0.015, -0.02, 0.02, 0.06)])
    fit = jaw_fit(points, solid, (0.0, 0.0), 0.0, SPEC, PIXEL_M)
    assert fit is not None and fit.edge_z_m > 0.01
    assert abs(fit.span_m - 0.03) < 2 * PIXEL_M
    points, solid = _table([(-0.015, 0.015, -0.02, 0.02, 0.03), (0.056, 0.06, -0.01, 0.01, 0.15)])  # a post under the palm
    assert jaw_fit(points, solid, (0.0, 0.0), 0.0, SPEC, PIXEL_M) is None


def test_a_pyramid_is_refused_where_its_faces_lean_in_and_a_flat_plate_is_held_at_its_foot() -> None:
    steps = [(-0.03 + 0.008 * k, 0.03 - 0.008 * k, -0.02, 0.02, 0.008 * (k + 1)) for k in range(4)]  # 45 degree faces
    points, solid = _table(steps)
    assert jaw_fit(points, solid, (0.0, 0.0), 0.0, SPEC, PIXEL_M) is None
    points, solid = _table([(-0.02, 0.02, -0.02, 0.02, 0.008)])  # 8 mm high
    fit = jaw_fit(points, solid, (0.0, 0.0), 0.0, SPEC, PIXEL_M)
    assert fit is not None and fit.edge_z_m < 0.002
