"""The wrist frame brought back to the exposure the networks were trained at, against the palm in its view."""

from __future__ import annotations

import numpy as np
import pytest

from perception.force.origripnet import load_shipped
from perception.force.preprocess import TRAINED_PALM_LEVEL, as_trained_exposure, palm_level
from sim_cell.interface import Command
from sim_cell.realism import SensorConfig
from sim_cell.world import CellConfig, SimCell


def _frame(gripper: str, obj: str, seed: int = 0, sensor: SensorConfig | None = None) -> np.ndarray:
    """The wrist frame after the fingers closed a little on nothing, in a clean cell or with the given sensor."""
    config = CellConfig(gripper=gripper, object=obj, seed=seed, wrist_sensor=sensor or SensorConfig())
    with SimCell(config) as cell:
        for _ in range(20):
            cell.act(Command(None, 30e3))
            cell.step()
        return cell.observe(wrist=True, overhead=False).wrist.rgb


@pytest.mark.parametrize(("gripper", "obj"), [("origami3", "egg"), ("origami2", "test-round-20")])
def test_the_clean_cells_palm_is_at_the_trained_level_and_its_frame_is_left_as_it_is(gripper: str, obj: str) -> None:
    rgb = _frame(gripper, obj)
    assert palm_level(rgb) == pytest.approx(TRAINED_PALM_LEVEL, rel=0.015)
    assert as_trained_exposure(rgb) is rgb


@pytest.mark.parametrize("seed", [2, 4])
def test_a_frame_at_another_exposure_comes_back_to_the_clean_one(seed: int) -> None:
    clean = _frame("origami3", "egg", seed).astype(float)
    exposed = _frame("origami3", "egg", seed, SensorConfig(exposure_spread=0.15))
    gain = palm_level(exposed) / palm_level(clean.astype(np.uint8))
    assert abs(gain - 1.0) > 0.03  # the seed draws an exposure the networks never saw ...
    assert np.abs(exposed - clean).mean() > 5.0  # 29.7 levels off on seed 4 (a gain of 0.85), 7.5 on seed 2 (1.04)
    assert np.abs(as_trained_exposure(exposed) - clean).mean() < 2.0  # ... and it is undone (1.0 to 1.7 off: the
    # trained level is the palm's over whole runs, within 1 % of this frame's; the clipped highlights stay clipped)


def test_a_palm_hidden_or_lit_otherwise_changes_nothing() -> None:
    rgb = _frame("origami3", "egg")
    dark = rgb.copy()
    dark[: rgb.shape[0] // 4] = 20  # the palm's rows covered
    assert as_trained_exposure(dark) is dark


def test_the_joint_networks_heat_maps_stay_as_sharp_at_a_darker_exposure() -> None:
    """A user-visible effect: at 0.8 of the trained exposure the heat maps widened past the monitor's occlusion level
    (0.34 of the image) before the correction; corrected, they spread as in the clean frame."""
    model = load_shipped("origami3")
    rgb = _frame("origami3", "egg")
    darker = np.clip(rgb.astype(np.float32) * 0.8, 0, 255).astype(np.uint8)
    _, clean_joints, clean_spread = model.estimate(rgb, 30e3)
    _, dark_joints, dark_spread = model.estimate(darker, 30e3)
    assert np.median(dark_spread) == pytest.approx(np.median(clean_spread), abs=0.005)
    assert np.abs(dark_joints - clean_joints).max() * 128 < 1.0  # the keypoints within a pixel
