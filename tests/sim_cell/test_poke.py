"""The poke station and its deformable materials, in real PyBullet: force, dent, hysteresis, variations."""

from __future__ import annotations

import numpy as np
import pytest

from perception.force.lstm.preprocess import centre_crop
from sim_cell.deformable import MATERIALS, Surface
from sim_cell.poke import PokeStation, Touch, Variation, stage_path

PRESS = [Touch(depth_m=0.012, speed_in_m_s=0.015, speed_out_m_s=0.015, dwell_s=0.1)]


@pytest.fixture(scope="module")
def sponge_press():
    with PokeStation(MATERIALS["sponge"]) as station:
        return station.run(PRESS)


@pytest.mark.parametrize("name", sorted(MATERIALS))
def test_each_material_left_alone_stays_at_rest(name):
    m = MATERIALS[name]
    assert m.top_height(m.column_xy()).min() > 0.0
    with PokeStation(m) as station:
        for _ in range(240):  # a second: the springs, gravity and the sticks balance; nothing rings or drifts
            station.body.apply_springs()
            station.step()
        z, v = station.body.state()
    assert np.abs(z).max() < 1e-4 and np.abs(v).max() < 1e-3


def test_the_materials_are_the_seeds_in_kind():
    assert {m.surface for m in MATERIALS.values()} == {Surface.BLOCK, Surface.SHELL, Surface.PAD, Surface.TUBE}


def test_the_stage_path_is_four_touches_back_to_the_start():
    touches = [Touch(0.01, 0.01, 0.02, 0.1)] * 4
    path, which = stage_path(touches, 0.006, 1 / 240, 0.25)
    assert path[0] == pytest.approx(0.0, abs=1e-4) and path[-1] == pytest.approx(0.0, abs=1e-9)
    assert path.max() == pytest.approx(0.016, abs=1e-9)
    assert sorted(set(which.tolist())) == [-1, 0, 1, 2, 3]
    assert np.abs(np.diff(path)).max() * 240 < 2 * 0.02  # a cosine ramp: at most pi/2 times the mean speed


def test_the_load_cell_reads_nothing_in_the_air_and_rises_as_the_rod_presses(sponge_press):
    r = sponge_press
    air = r.stage_m < 0.005  # the tip starts 6 mm above the surface
    assert np.abs(r.force_n[air]).max() < 0.01
    deepest = int(np.argmax(r.stage_m))
    assert 0.5 < r.force_n[deepest] < r.force_n.max() + 1e-6 < 6.0  # the sponge's forces are the seed's (1 to 3.5 N)
    pressing = r.loading & (r.stage_m > 0.008) & (r.stage_m < 0.9 * r.stage_m.max())  # before the stage slows down
    assert np.all(np.diff(r.force_n[pressing]) > 0.0)  # (where it slows, the damping's share of the push relaxes)


def test_unloading_reads_less_than_loading_at_the_same_travel(sponge_press):
    r = sponge_press
    travel = 0.006 + 0.008  # 8 mm into the surface
    down = np.argmin(np.where(r.loading, np.abs(r.stage_m - travel), np.inf))
    up = np.argmin(np.where(~r.loading & (r.touch == 0), np.abs(r.stage_m - travel), np.inf))
    assert abs(r.stage_m[down] - r.stage_m[up]) < 0.0005
    assert r.force_n[down] - r.force_n[up] > 0.1 * r.force_n[down]  # the columns' friction: a hysteresis loop


def test_the_dent_shows_in_the_centre_of_the_image_and_nowhere_far(sponge_press):
    r = sponge_press
    rest, deep = r.rgb[0].astype(float), r.rgb[int(np.argmax(r.force_n))].astype(float)
    centre = np.abs(centre_crop(deep, 0.5) - centre_crop(rest, 0.5)).mean()
    corner = np.abs(deep[:16, :16] - rest[:16, :16]).mean()
    assert centre > 5.0 and corner < 0.5


@pytest.mark.slow  # two presses of their own
def test_a_stiff_shell_pushes_back_harder_than_a_sponge_for_the_same_press():
    with PokeStation(MATERIALS["bottle"]) as station:
        bottle = station.run([Touch(0.008, 0.015, 0.015, 0.0)])
    with PokeStation(MATERIALS["sponge"]) as station:
        sponge = station.run([Touch(0.008, 0.015, 0.015, 0.0)])
    assert bottle.force_n.max() > 2.0 * sponge.force_n.max()


def test_the_light_change_dims_the_image_and_the_pose_tilts_the_rod():
    tube = MATERIALS["tube"]
    with PokeStation(tube) as normal, PokeStation(tube, Variation.LIGHT) as light, \
            PokeStation(tube, Variation.POSE) as pose:
        assert light.render().mean() < 0.9 * normal.render().mean()
        assert np.degrees(np.arccos(-pose.axis[2])) == pytest.approx(5.0)
        moved = np.abs(pose.render().astype(float) - normal.render().astype(float)).max(axis=2) > 40
        assert moved.sum() > 20  # the rod's pixels
