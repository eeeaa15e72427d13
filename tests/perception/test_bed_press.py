"""The bed's press predicted from the depth image: the pins a surface meets at the press's lowest height."""

from __future__ import annotations

import numpy as np

from controllers.grip import BedConfig, BedGrip
from perception.force.sources import ForceEstimate
from perception.grasp.choice import BED_TABLE_MARGIN_M, BED_TOP_CLEARANCE_M, bed_grasp_z, bed_press_n
from sim_cell.grippers import make_gripper
from sim_cell.interface import GraspPlan

PIXEL_M = 0.002
SPEC = make_gripper("jamming").spec
PUSH_N = SPEC.pin_bed.push_n


def _table(boxes: list[tuple[float, float, float, float, float]]) -> tuple[np.ndarray, np.ndarray]:
    """World points of a 20 x 20 cm patch of table at PIXEL_M with boxes (x0, x1, y0, y1, height) on it."""
    xs = np.arange(-0.1, 0.1, PIXEL_M) + PIXEL_M / 2
    x, y = np.meshgrid(xs, xs)
    z = np.zeros_like(x)
    for x0, x1, y0, y1, h in boxes:
        z[(x >= x0) & (x <= x1) & (y >= y0) & (y <= y1)] = h
    return np.stack([x, y, z], axis=-1), np.full(x.shape, PIXEL_M)


def _press(points: np.ndarray, pixel_m: np.ndarray, xy: tuple[float, float] = (0.0, 0.0), yaw: float = 0.0) -> float:
    top = float(points[..., 2].max())
    return bed_press_n(points, pixel_m, xy, yaw, bed_grasp_z(SPEC, top), SPEC)


def test_a_low_object_lets_every_pin_meet_it_or_the_table() -> None:
    points, pixel = _table([(-0.02, 0.02, -0.02, 0.02, 0.02)])  # 2 cm high: the pins beside it reach the table
    assert _press(points, pixel) == SPEC.pin_bed.pins**2 * PUSH_N


def test_a_tall_object_reads_only_the_pins_over_it() -> None:
    # 10 cm high, 4 cm square: the press ends on the pins' travel, the pins beside it in the air. Pins sit every
    # 8.5 mm; those at 0, 8.5 and 17 mm from the axis have their 4.2 mm tips over the box's 20 mm half width.
    points, pixel = _table([(-0.02, 0.02, -0.02, 0.02, 0.10)])
    assert _press(points, pixel) == 25 * PUSH_N
    assert _press(points, pixel, yaw=np.pi / 2) == 25 * PUSH_N  # the square bed turned by a right angle


def test_a_press_whose_hanging_pins_would_end_at_the_table_stops_short_of_it() -> None:
    # 4.5 cm high: at its travel the press would leave the hanging tips 0.5 mm above the table, where which of
    # them touch is a matter of depth noise; it stops with them 3 mm above it and reads the pins on the box alone
    top = SPEC.press_travel_m - BED_TOP_CLEARANCE_M + 0.0005
    points, pixel = _table([(-0.02, 0.02, -0.02, 0.02, top)])
    assert np.isclose(bed_grasp_z(SPEC, top) - SPEC.head_depth_m, BED_TABLE_MARGIN_M)
    assert _press(points, pixel) == 25 * PUSH_N
    for clear in (-0.004, 0.004):  # tips clear of the margin, below or above the table: the travel decides
        high = SPEC.press_travel_m - BED_TOP_CLEARANCE_M + clear
        assert np.isclose(bed_grasp_z(SPEC, high) - SPEC.head_depth_m, clear)


def test_a_pixel_is_a_patch_so_a_tip_over_its_edge_meets_it() -> None:
    # the box's edge at 22 mm; the pins at 25.5 mm reach to 21.3 mm with their tips, so they meet it (all but the
    # four corner pins, 4.9 mm from its corner: 7 x 7 - 4). The last pixel on it has its centre at 21 mm, 4.5 mm
    # from their axes, outside the tip: its patch, 1 mm either side, is not
    points, pixel = _table([(-0.022, 0.022, -0.022, 0.022, 0.10)])
    assert _press(points, pixel) == 45 * PUSH_N
    assert _press(points, pixel * 0.0) == 25 * PUSH_N  # seen as points, the tips miss it


def test_the_press_target_is_the_plans_prediction_up_to_the_beds_full_press() -> None:
    config = BedConfig()

    def plan(press_n: float) -> GraspPlan:
        return GraspPlan("jamming", 0.5, 0.0, 0.0, 0.05, 0.1, 0.0, 0.7, press_n)

    assert BedGrip(config, SPEC, np.inf, plan(8.5).press_n).target_n == 8.5  # a tall object's pins over it
    assert BedGrip(config, SPEC, np.inf, plan(40.0).press_n).target_n == config.press_target_n  # every pin, capped
    assert BedGrip(config, SPEC, np.inf, plan(0.0).press_n).target_n == config.press_target_n  # no prediction


def test_the_press_goes_on_past_a_predicted_target_to_its_margin_but_never_past_the_full_press() -> None:
    config = BedConfig()

    def stops_at(predicted_n: float) -> float:
        grip = BedGrip(config, SPEC, np.inf, predicted_n)
        for k, value in enumerate(np.arange(0.0, 40.0, 0.01)):  # a slow, steady rise (1 N/s): no lead to speak of
            if grip.pressed(ForceEstimate(float(value), 0.01, True, k * 0.01)):
                return float(value)
        return np.inf

    lead = 1.0 * config.stop_lead_s  # the stop leads the reading by its rise over the brake
    assert abs(stops_at(10.0) - ((1 + config.beyond) * 10.0 - lead)) < 0.02  # a predicted 10 N: on to 11.5 N (or the bottom)
    assert abs(stops_at(24.0) - (config.press_target_n - lead)) < 0.02  # ... never past the full press


def _pins_touching_one_by_one(points: np.ndarray, pixel_m: np.ndarray, xy: tuple[float, float], yaw: float,
                              grasp_z_m: float) -> int:
    """The press's definition, pin by pin: a pin touches where a pixel's patch (its nearest part to the pin's axis)
    lies under the round tip and above the tip's surface there."""
    bed = SPEC.pin_bed
    offsets = (np.arange(bed.pins) - (bed.pins - 1) / 2) * bed.pitch_m
    flat, half = points.reshape(-1, 3), pixel_m.reshape(-1) / 2
    tip_z = grasp_z_m - SPEC.head_depth_m
    count = 0
    for v in offsets:
        for u in offsets:
            pin = (xy[0] + np.cos(yaw) * u - np.sin(yaw) * v, xy[1] + np.sin(yaw) * u + np.cos(yaw) * v)
            r = np.maximum(np.hypot(flat[:, 0] - pin[0], flat[:, 1] - pin[1]) - half, 0.0)
            under = r < bed.tip_radius_m
            surface = tip_z + bed.tip_radius_m - np.sqrt(np.maximum(bed.tip_radius_m**2 - r[under] ** 2, 0.0))
            count += bool(np.any(flat[under, 2] > surface))
    return count


def test_the_press_counts_the_pins_that_one_by_one_touch() -> None:
    """On bumpy objects, random bed poses and heights: the vectorised count is the pin-by-pin definition's."""
    rng = np.random.default_rng(5)
    points, pixel_m = _table([(-0.03, 0.02, -0.025, 0.03, 0.035), (0.0, 0.05, -0.05, -0.01, 0.012)])
    points[..., 2] += np.where(points[..., 2] > 0, rng.normal(0, 0.002, points.shape[:2]), 0.0)
    counts = set()
    for _ in range(25):
        xy = tuple(rng.uniform(-0.03, 0.03, 2))
        yaw, z = rng.uniform(-np.pi, np.pi), SPEC.head_depth_m + rng.uniform(0.0, 0.05)
        n = _pins_touching_one_by_one(points, pixel_m, xy, yaw, z)
        assert bed_press_n(points, pixel_m, xy, yaw, z, SPEC) == PUSH_N * n
        counts.add(n)
    assert len(counts) > 5  # poses with few and with many pins down: the comparison is not of two zeros
