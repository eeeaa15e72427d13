"""The force data set: its format round-trips, bad shards fail in one line, collection resumes."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from app.force.collect import EpisodeSpec, collect, protocol, run_episode
from perception.force.dataset import ARRAYS, DatasetError, ForceDataset, write_shard
from perception.force.keypoints import project
from sim_cell.interface import Command
from sim_cell.objects import OBJECTS
from sim_cell.world import CellConfig, SimCell


def _arrays(n: int = 5, k: int = 8) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(0)
    force = rng.uniform(0, 3, n).astype(np.float32)
    return {"rgb": rng.integers(0, 255, (n, 16, 16, 3), dtype=np.uint8), "pressure_pa": rng.uniform(0, 8e4, n).astype(np.float32),
            "keypoints_px": rng.uniform(0, 128, (n, k, 2)).astype(np.float32), "force_n": force, "contact": force > 0.1,
            "command_pa": rng.uniform(0, 8e4, n).astype(np.float32), "stamp_s": np.arange(n, dtype=np.float32) / 15}


def test_round_trip(tmp_path: Path) -> None:
    ds = ForceDataset(tmp_path / "d", create=True)
    arrays = _arrays()
    ds.add("ep0", *write_shard(ds.root, "ep0", arrays), {"gripper": "origami3", "object": "test-flat-20"})
    again = ForceDataset(tmp_path / "d")
    [ep] = again.select(gripper="origami3")
    loaded = again.load(ep)
    assert set(loaded) == set(ARRAYS)
    for key in ARRAYS:
        np.testing.assert_array_equal(loaded[key], arrays[key])
        assert loaded[key].dtype == arrays[key].dtype
    assert again.select(gripper="origami2") == []


def test_corrupt_and_mismatched_shards(tmp_path: Path) -> None:
    ds = ForceDataset(tmp_path, create=True)
    ds.add("ep0", *write_shard(tmp_path, "ep0", _arrays()), {})
    shard = tmp_path / "episodes" / "ep0.npz"
    data = bytearray(shard.read_bytes())
    data[len(data) // 2] ^= 0xFF
    shard.write_bytes(bytes(data))
    with pytest.raises(DatasetError, match="corrupt shard"):
        ds.load(ds.episodes[0])
    shard.write_bytes(bytes(data[:100]))  # cut short, checksum not consulted
    with pytest.raises(DatasetError, match="corrupt shard"):
        ds.load(ds.episodes[0], verify=False)
    shard.unlink()
    with pytest.raises(DatasetError, match="shard missing"):
        ds.load(ds.episodes[0])
    manifest = json.loads((tmp_path / "manifest.json").read_text())
    (tmp_path / "manifest.json").write_text(json.dumps(manifest | {"version": 99}))
    with pytest.raises(DatasetError, match="format version 99"):
        ForceDataset(tmp_path)
    with pytest.raises(DatasetError, match="no manifest"):
        ForceDataset(tmp_path / "nothing")


def test_markers_project_onto_their_colour() -> None:
    """The joint labels are where the markers are drawn: the projected pixel has the marker's hue."""
    with SimCell(CellConfig(gripper="origami3", object="test-flat-20")) as cell:
        for _ in range(30):
            cell.act(Command(None, 50e3))
            cell.step()
        obs = cell.observe(wrist=True, overhead=False)
        pixels = project(obs.markers_m.reshape(-1, 3), obs.wrist)
        colours = cell.gripper_model.marker_colors().reshape(-1, 3)
    hits = 0
    for (u, v), colour in zip(pixels, colours):
        seen = obs.wrist.rgb[int(v), int(u)].astype(float) / 255
        hits += float(np.dot(seen / (np.linalg.norm(seen) + 1e-9), colour / np.linalg.norm(colour))) > 0.97
    assert hits >= 6  # the proximal markers may hide behind the palm


def test_episode_follows_its_profile() -> None:
    """A step-wise episode: pressure rises and falls in steps, the object is gripped, labels line up."""
    frames = run_episode(EpisodeSpec("t", "origami3", "test-flat-30", "green", "steps", 4))
    assert frames["rgb"].shape[1:] == (128, 128, 3)
    assert frames["keypoints_px"].shape[1:] == (8, 2)
    assert frames["pressure_pa"].max() > 30e3 and frames["pressure_pa"][-1] < 5e3
    assert frames["force_n"].max() > 1.0 and frames["force_n"][0] == 0.0
    np.testing.assert_array_equal(frames["contact"], frames["force_n"] > 0.1)


def test_a_real_world_episode_labels_the_same_grip_on_the_real_worlds_frames() -> None:
    """`collect force --world real`: episodes of their own (ids ending in _real, their own seeds); the same spec in
    the real world grips alike (the camera's noise and the table's grain act on the image only), and its frames are
    the noisy camera's, with the markers still where the labels put them."""
    clean = protocol(0, "fragile")
    real = protocol(0, "fragile", "real")
    assert len(real) == len(clean) and all(s.id.endswith("_real") and s.world == "real" for s in real)
    assert not {s.id for s in real} & {s.id for s in clean} and {s.seed for s in real} != {s.seed for s in clean}
    spec = EpisodeSpec("t", "origami3", "test-flat-30", "green", "steps", 4)
    a, b = run_episode(spec), run_episode(dataclasses.replace(spec, world="real"))
    np.testing.assert_allclose(a["force_n"], b["force_n"], atol=1e-6)
    np.testing.assert_allclose(a["keypoints_px"], b["keypoints_px"], atol=1e-4)
    changed = np.abs(a["rgb"].astype(int) - b["rgb"].astype(int))
    assert (changed > 0).mean() > 0.5 and changed.mean() > 2.0  # read noise of 3/255 on every pixel, and the exposure


@pytest.mark.slow  # among the default run's longest (33 to 53 s beside an evaluation): CI's slow step runs it
def test_collection_resumes_without_redoing(tmp_path: Path) -> None:
    out = tmp_path / "data"
    first = collect(out, 2, workers=1, log=lambda s: None)
    assert first["new_episodes"] == 2 and first["frames_per_s_per_worker"] > 0
    stamp = {ep.id: (out / ep.file).stat().st_mtime_ns for ep in ForceDataset(out).episodes}
    (out / "episodes" / "half-written.npz.tmp").write_bytes(b"partial")
    second = collect(out, 3, workers=1, log=lambda s: None)
    assert second["new_episodes"] == 1 and second["episodes"] == 3
    assert not list((out / "episodes").glob("*.tmp"))
    ds = ForceDataset(out)
    assert [e.id for e in ds.episodes] == sorted(s.id for s in protocol()[:3])
    assert all((out / ep.file).stat().st_mtime_ns == stamp[ep.id] for ep in ds.episodes if ep.id in stamp)
    corrupt = ds.episodes[0]
    with open(out / corrupt.file, "r+b") as f:  # a disk error or a copy cut short: the file is there, its bytes are not
        f.seek(100)
        f.write(b"\xff" * 16)
    said: list[str] = []
    third = collect(out, 3, workers=1, log=said.append)
    assert third["new_episodes"] == 1, said
    assert any("corrupt shard" in s and corrupt.id in s for s in said), said
    ForceDataset(out).load(next(e for e in ForceDataset(out).episodes if e.id == corrupt.id))  # checks its checksum


def test_a_fragile_episode_grips_where_the_controller_grips() -> None:
    """The fragile suite's collection ran every episode into an AttributeError once (a grasp field gone): one
    gentle episode of the wafer holds low forces on the load cell."""
    spec = next(s for s in protocol(0, "fragile") if s.object == "wafer" and s.profile == "gentle")
    frames = run_episode(spec)
    assert 0.05 < frames["force_n"].max() < 1.0 and frames["contact"].any()


def test_the_shapes_suite_holds_none_of_the_judged_objects_and_grips_its_own() -> None:
    """Cell shapes and random_urdfs of 000 to 499 only, each squeezed along x; an object too wide for the open
    fingers is closed on in the air (frames without contact, no crushing from above)."""
    specs = protocol(0, "shapes")
    judged = {n for n, o in OBJECTS.items() if o.category in ("test", "unseen", "fragile")}
    assert specs and not {s.object for s in specs} & judged
    assert all(int(s.object.split("/")[1]) < 500 for s in specs if s.object.startswith("random_urdfs/"))
    gripped = run_episode(next(s for s in specs if s.id == "origami3_238_green_carry_0"))
    assert gripped["force_n"].max() > 1.0
    wide = run_episode(next(s for s in specs if s.id == "origami3_016_black_carry_0"))  # 97 mm across, 88 mm opening
    assert wide["force_n"].max() == 0.0 and len(wide["force_n"]) > 50
