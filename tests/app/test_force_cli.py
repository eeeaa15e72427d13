"""The force commands: a corrupt shard, a missing or mismatched weight file give one line and exit 2."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from perception.force.dataset import ForceDataset, write_shard
from perception.force.origripnet import WEIGHTS_DIR, read_manifest
from tests.conftest import HANG_GUARD_S


def gripcell(*args: str, env: dict | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "app.cli", *args], capture_output=True, text=True, timeout=HANG_GUARD_S,
                          env={**os.environ, **(env or {})})


def _one_line_exit_2(proc: subprocess.CompletedProcess, needle: str) -> None:
    """Exit 2 with one error line (after any progress lines), and no traceback."""
    assert proc.returncode == 2, proc.stderr
    errors = [line for line in proc.stderr.splitlines() if line.startswith("gripcell:")]
    assert len(errors) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert needle in errors[0] and proc.stderr.strip().endswith(errors[0]), errors[0]


@pytest.mark.slow  # CI's slow step runs it (the default run stays well under 6 minutes)
def test_corrupt_shard_stops_training(tmp_path: Path) -> None:
    ds = ForceDataset(tmp_path, create=True)
    n = 6
    arrays = {"rgb": np.zeros((n, 128, 128, 3), np.uint8), "pressure_pa": np.zeros(n, np.float32),
              "keypoints_px": np.zeros((n, 8, 2), np.float32), "force_n": np.zeros(n, np.float32),
              "contact": np.zeros(n, bool), "command_pa": np.zeros(n, np.float32), "stamp_s": np.zeros(n, np.float32)}
    meta = {"gripper": "origami3", "category": "test", "end": "flat", "object": "test-flat-20", "background": "white",
            "profile": "hold"}
    for i in range(12):
        ds.add(f"ep{i}", *write_shard(tmp_path, f"ep{i}", arrays), meta)
    shard = tmp_path / "episodes" / "ep3.npz"
    shard.write_bytes(shard.read_bytes()[:-40] + b"\0" * 40)
    _one_line_exit_2(gripcell("train", "force", "--data", str(tmp_path), "--out", str(tmp_path / "out")), "corrupt shard")
    _one_line_exit_2(gripcell("train", "force", "--data", str(tmp_path / "none")), "no manifest.json")


@pytest.mark.slow  # 20 s here: CI's slow step runs it
def test_bad_weights_are_one_line(tmp_path: Path) -> None:
    weights = tmp_path / "weights"
    shutil.copytree(WEIGHTS_DIR, weights)
    env = {"GRIPCELL_WEIGHTS_DIR": str(weights)}
    force, graph = weights / "origripnet_origami3.pt", weights / "origripnet_origami3.onnx"
    force.write_bytes(force.read_bytes()[:5000])
    _one_line_exit_2(gripcell("eval", "force", "--quick", env=env), "does not match its manifest checksum")
    shutil.copyfile(weights / "joints_origami3.pt", force)  # a valid file of the wrong kind
    _one_line_exit_2(gripcell("eval", "force", "--quick", env=env), "origripnet_origami3.pt")
    shutil.copyfile(weights / "origripnet_origami2.onnx", graph)  # the run's graph: another design's
    _one_line_exit_2(gripcell("run", "--force-source", "origripnet", env=env), "does not match its manifest checksum")
    graph.unlink()
    _one_line_exit_2(gripcell("run", "--force-source", "origripnet", env=env), "weight file missing")
    manifest = json.loads((weights / "manifest.json").read_text())
    del manifest["grippers"]["origami3"]["onnx"]
    (weights / "manifest.json").write_text(json.dumps(manifest))
    _one_line_exit_2(gripcell("run", "--force-source", "origripnet", env=env), "gripcell export force")
    _one_line_exit_2(gripcell("run", "--force-source", "origripnet", env={"GRIPCELL_WEIGHTS_DIR": str(tmp_path / "none")}),
                     "missing")


def _tiny_data_set(root: Path, shapes: bool, background: str = "white") -> None:
    """Blank frames under every category the campaign reads, each split present, both designs: enough for the shipped
    run of origami3 to train (one epoch), be measured and shipped. background: the test objects' (Table III's
    protocol trains on the flat ones on black); their contact alternates frame by frame."""
    from app.force.collect import PROFILES, UNSEEN_OBJECTS
    from perception.force.dataset import split_of

    ds = ForceDataset(root, create=True)
    rng = np.random.default_rng(0)

    def add(gripper: str, category: str, obj: str, profile: str, split: str, k: int, end: str | None,
            world: str = "clean") -> None:
        joints = 3 if gripper == "origami3" else 2
        episode = next(f"{gripper}-{category}-{obj}-{profile}-{k}-{i}" for i in range(10_000)
                       if split_of(f"{gripper}-{category}-{obj}-{profile}-{k}-{i}") == split)
        n = 4
        arrays = {"rgb": rng.integers(0, 255, (n, 128, 128, 3), dtype=np.uint8),
                  "pressure_pa": rng.uniform(0, 8e4, n).astype(np.float32),
                  "keypoints_px": rng.uniform(20, 100, (n, 2 * (joints + 1), 2)).astype(np.float32),
                  "force_n": rng.uniform(0, 3, n).astype(np.float32),
                  "contact": np.arange(n) % 2 == 0 if category == "test" else np.ones(n, bool),
                  "command_pa": np.zeros(n, np.float32), "stamp_s": np.arange(n, dtype=np.float32) / 15}
        ds.add(episode, *write_shard(root, episode, arrays), {"gripper": gripper, "category": category, "object": obj,
                                                              "end": end, "profile": profile, "world": world,
                                                              "background": background if category == "test" else "white"})

    for gripper in ("origami3", "origami2"):
        for split in ("train", "val", "test"):
            for k, profile in enumerate(PROFILES):
                add(gripper, "test", f"test-{('flat', 'round')[k % 2]}-20", profile, split, k, ("flat", "round")[k % 2])
            if gripper == "origami3":
                add(gripper, "fragile", "wafer", "gentle", split, 0, None)
                add(gripper, "fragile", "wafer", "gentle", split, 1, None, world="real")
            if shapes:  # `collect force --suite shapes` collects both designs
                add(gripper, "urdf", "random_urdfs/016/016.urdf", "steps", split, 0, None)
        for obj in UNSEEN_OBJECTS:
            add(gripper, "unseen", obj, "hold", "train", 0, None)


def test_the_real_worlds_episodes_are_in_no_split_a_network_trains_or_is_shipped_on(tmp_path: Path) -> None:
    """They judge (`calibrate force`); trained on, they made the fragile bench worse (README)."""
    from app.force.campaign import GripperData
    from perception.force.train import TrainConfig

    _tiny_data_set(tmp_path, shapes=True)
    ds = ForceDataset(tmp_path)
    assert any(e.meta["world"] == "real" for e in ds.episodes)
    data = GripperData(ds, "origami3", 64, TrainConfig(frame_stride=1), lambda s: None)
    for split in ("train", "val", "test", "unseen", "fragile_train", "fragile_val", "fragile_test", "shapes_train"):
        frames = getattr(data, split)
        assert all(frames.episodes[i].meta.get("world", "clean") == "clean" for i in np.unique(frames.episode)), split
    assert len(data.fragile_train) and len(data.fragile_test)


def _gripped_quick_episode() -> dict[str, np.ndarray]:
    """The quick set's origami3 episode gripped hardest, as a data set episode's arrays (15 frames a second)."""
    quick = np.load(WEIGHTS_DIR / "quick_set.npz")
    ep = quick["origami3__episode"]
    gripped = max(np.unique(ep), key=lambda k: quick["origami3__force_n"][ep == k].max())
    arrays = {k: quick[f"origami3__{k}"][ep == gripped] for k in ("rgb", "pressure_pa", "keypoints_px", "force_n", "contact")}
    n = len(arrays["force_n"])
    return arrays | {"command_pa": np.zeros(n, np.float32), "stamp_s": np.arange(n, dtype=np.float32) / 15}


def test_calibrates_replay_filters_with_the_frame_to_frame_error_it_has_just_measured(tmp_path: Path) -> None:
    """The unseen objects' replay weighs each frame by the jitter model passed to it, not the manifest's: the first
    calibrate after a ship had filtered with the model of the networks shipped before (or none)."""
    from app.force.estimators import replay_episodes
    from perception.force.physics import PhysicsNoise

    ds = ForceDataset(tmp_path, create=True)
    ds.add("origami3_wafer_0", *write_shard(tmp_path, "origami3_wafer_0", _gripped_quick_episode()),
           {"gripper": "origami3", "category": "unseen", "object": "wafer"})
    ds = ForceDataset(tmp_path)
    shipped = read_manifest()["grippers"]["origami3"]["noise_jitter_sigma_n"]

    def filtered(jitter: tuple[float, ...] | None) -> np.ndarray:
        return replay_episodes(ds, ds.episodes, "origami3", PhysicsNoise(), lambda s: None, None, jitter)[0] \
            .filtered_n["origripnet"]

    assert np.array_equal(filtered(None), filtered(tuple(shipped)))  # none given: the manifest's
    assert not np.allclose(filtered(tuple(10.0 * np.asarray(shipped))), filtered(None), atol=1e-3)


def test_calibrate_measures_the_network_on_each_worlds_own_frames(tmp_path: Path) -> None:
    """`calibrate force`'s real-world rows: the network's error per bin on the real world's held-out episodes beside
    the clean ones' of the same suite, and the same grips collected again from their seeds in the clean camera. Here
    the real world's camera is covered (every frame the occlusion's grey) over the same grip: its error is the larger,
    and the grip collected again in the clean camera reads as a clean one; without real-world episodes there are no
    rows."""
    from app.force.calibrate import real_world_error
    from perception.force.dataset import split_of

    arrays = _gripped_quick_episode()
    ds = ForceDataset(tmp_path, create=True)
    for world, rgb in (("clean", arrays["rgb"]), ("real", np.full_like(arrays["rgb"], (96, 80, 70)))):
        episode = next(f"origami3_wafer_{world}_{i}" for i in range(1000) if split_of(f"origami3_wafer_{world}_{i}") == "test")
        ds.add(episode, *write_shard(tmp_path, episode, arrays | {"rgb": rgb}),
               {"id": episode, "gripper": "origami3", "category": "fragile", "object": "wafer", "world": world,
                "background": "white", "profile": "slow", "seed": 5})
        if world == "clean":
            assert real_world_error(ForceDataset(tmp_path), 0, lambda s: None) == {}
    row = real_world_error(ForceDataset(tmp_path), 0, lambda s: None)["origami3"]
    assert row["categories"] == ["fragile"] and row["clean"]["episodes"] == row["real"]["episodes"] == 1
    assert row["clean"]["frames"] == row["real"]["frames"] > 50
    assert max(row["real"]["sigma_n"][1:]) > 2 * max(row["clean"]["sigma_n"][1:])
    again = row["real_camera_clean"]  # the spec's slow ramp, collected in the cell: a grip of its own, in contact
    assert again["episodes"] == 1 and again["frames"] > 50
    assert max(again["sigma_n"][1:]) < max(row["real"]["sigma_n"][1:]) / 2


def test_a_cached_network_is_trained_again_when_the_data_it_learned_from_changed(tmp_path: Path) -> None:
    """A run is reloaded while its training episodes are the same; one more training episode, and it is trained
    again (a data set collected again or grown had been served the old networks)."""
    from app.force.campaign import Campaign, RunSpec
    from perception.force.dataset import split_of
    from perception.force.train import TrainConfig

    _tiny_data_set(tmp_path / "data", shapes=False)
    said: list[str] = []
    cfg = TrainConfig(epochs=1, joint_epochs=1, mlp_epochs=1, min_steps=0)
    spec = RunSpec("origami3", "p+j")
    Campaign(tmp_path / "data", tmp_path / "out", cfg, said.append).force_net(spec)
    assert sum("training origami3_compact_p+j" in s for s in said) == 1
    said.clear()
    Campaign(tmp_path / "data", tmp_path / "out", cfg, said.append).force_net(spec)
    assert not any("training" in s for s in said), said  # the same data: reloaded, joints and force
    ds = ForceDataset(tmp_path / "data")
    like = next(e for e in ds.select(gripper="origami3", category="test") if split_of(e.id) == "train")
    new = next(f"extra-{i}" for i in range(1000) if split_of(f"extra-{i}") == "train")
    ds.add(new, *write_shard(tmp_path / "data", new, ds.load(like)), like.meta)
    Campaign(tmp_path / "data", tmp_path / "out", cfg, said.append).force_net(spec)
    assert any("trained on other data" in s for s in said), said
    assert sum("training origami3_compact_p+j" in s for s in said) == 1


def test_a_force_network_of_few_frames_trains_to_the_step_budget_and_a_cached_one_short_of_it_again(
        tmp_path: Path) -> None:
    """A network of few frames trains for as many epochs as `min_steps` needs (Table III's, on about 1,300 frames, had
    252 steps from 12 epochs); a network cached in the runs folder under another budget is trained again, not served."""
    import dataclasses

    from app.force.campaign import Campaign, RunSpec, trained_to_budget
    from perception.force.train import TrainConfig, batches_per_epoch, force_epochs
    from perception.force.weights import load

    assert force_epochs(1296, TrainConfig()) == 67  # 21 batches of 64 an epoch: 1,407 steps
    assert force_epochs(7832, TrainConfig()) == 12  # the Round+Flat networks' 12 epochs already make 1,476
    assert force_epochs(1296, TrainConfig(min_steps=0)) == 12
    _tiny_data_set(tmp_path / "data", shapes=False)
    said: list[str] = []
    cfg = TrainConfig(epochs=1, joint_epochs=1, mlp_epochs=1, min_steps=0)
    spec = RunSpec("origami3", "p+j")
    c = Campaign(tmp_path / "data", tmp_path / "out", cfg, said.append)
    c.force_net(spec)
    info = load(c.runs / f"{spec.key}.pt", "force", "origami3")[1]["metrics"]
    per_epoch = batches_per_epoch(info["train_frames"], cfg)
    assert len(info["history"]) == 1 and trained_to_budget(info, cfg)
    more = dataclasses.replace(cfg, min_steps=3 * per_epoch)  # the same folder's budget raised, as a new default is
    assert not trained_to_budget(info, more)
    said.clear()
    raised = Campaign(tmp_path / "data", tmp_path / "out", more, said.append)
    raised.runs = c.runs  # the first one's folder: what OUT/runs holds when the default's budget changes
    raised.force_net(spec)
    assert any("trained 1 epoch(s), where the budget is now 3" in s for s in said), said
    assert len(load(c.runs / f"{spec.key}.pt", "force", "origami3")[1]["metrics"]["history"]) == 3


@pytest.mark.slow  # half a minute here (four networks trained an epoch): CI's slow step runs it
def test_table_iii_through_the_loop_scores_its_raw_row_as_table_iii_does(tmp_path: Path) -> None:
    """`calibrate force`'s Table III through the loop's contact: the same network and episodes as `eval force`'s Table
    III (its raw row is that table's figure, design by design), and the loop's own rows scored on the same frames."""
    from app.force.campaign import Campaign
    from app.force.loop_contact import ROWS, table3_loop
    from app.force.tables import table3
    from perception.force.origripnet import physics_noise
    from perception.force.train import TrainConfig

    _tiny_data_set(tmp_path / "data", shapes=False, background="black")
    cfg = TrainConfig(epochs=1, joint_epochs=1, mlp_epochs=1, min_steps=0)
    physics = {g: physics_noise(g) for g in ("origami3", "origami2")}
    got = table3_loop(tmp_path / "data", tmp_path / "campaign", physics, lambda s: None, cfg=cfg)
    table = table3(Campaign(tmp_path / "data", tmp_path / "campaign", cfg, lambda s: None))["img+p+j"]["per_gripper"]
    for g in ("origami3", "origami2"):
        assert got["per_gripper"][g][ROWS[0]] == pytest.approx(table[g])
        for row in ROWS[1:]:
            scores = got["per_gripper"][g][row]
            assert 0.0 <= scores["false_contact_rate"] <= 1.0 and 0.0 <= scores["recall_avg"] <= 1.0


@pytest.mark.slow  # 20 s here (a wide joint network and a force network trained an epoch): CI's slow step runs it
def test_the_test_objects_and_shapes_train_set_adds_the_shapes_and_no_fragile_episode(tmp_path: Path) -> None:
    """`round+flat+shapes` (origami2's shipped set): the test objects' training frames and the shapes suite's, with
    the wide joint network trained on the same frames; origami3's fragile episodes, and the real world's, stay out."""
    from app.force.campaign import Campaign, RunSpec, episode_mask
    from perception.force.train import TrainConfig
    from perception.force.weights import load

    _tiny_data_set(tmp_path / "data", shapes=True)
    c = Campaign(tmp_path / "data", tmp_path / "campaign", TrainConfig(epochs=1, joint_epochs=1, mlp_epochs=1, min_steps=0),
                 lambda s: None)
    for gripper in ("origami2", "origami3"):
        spec = RunSpec(gripper, "img+p+j", "round+flat+shapes")
        c.force_net(spec)
        data = c.gripper(gripper)
        _, info = load(c.runs / f"{spec.key}.pt", "force", gripper)
        expected = int(episode_mask(data.train, ("round", "flat"), None).sum()) + len(data.shapes_train)
        assert len(data.shapes_train) > 0 and info["metrics"]["train_frames"] == expected
        assert c.joints_path(spec).name == f"joints_{gripper}_compact_wide.pt" and c.joints_path(spec).exists()


def test_networks_trained_under_another_config_live_apart_from_the_defaults(tmp_path: Path) -> None:
    from app.force.campaign import runs_folder
    from perception.force.train import TrainConfig

    assert runs_folder(tmp_path, TrainConfig()) == tmp_path / "runs"
    jittered = runs_folder(tmp_path, TrainConfig(sensor_jitter=True))
    reseeded = runs_folder(tmp_path, TrainConfig(seed=2, epochs=3))
    assert jittered == tmp_path / "runs" / "sensor-jitter" and reseeded == tmp_path / "runs" / "epochs-3_seed-2"
    assert runs_folder(tmp_path, TrainConfig(augment=False)) == tmp_path / "runs" / "augment-False"


@pytest.mark.slow  # a minute here (two networks trained an epoch, the ONNX export): CI's slow step runs it
def test_one_design_is_shipped_with_its_wide_joint_network_and_the_other_left(tmp_path: Path) -> None:
    weights = tmp_path / "weights"
    shutil.copytree(WEIGHTS_DIR, weights)
    before = json.loads((weights / "manifest.json").read_text())
    env = {"GRIPCELL_WEIGHTS_DIR": str(weights)}
    _tiny_data_set(tmp_path / "none", shapes=False)
    args = ("train", "force", "--ship", "--gripper", "origami3", "--train-on", "round+flat+fragile+shapes", "--sensor-jitter",
            "--epochs", "1", "--out", str(tmp_path / "campaign"))
    _one_line_exit_2(gripcell(*args, "--data", str(tmp_path / "none"), env=env), "no shapes-suite episodes")
    _tiny_data_set(tmp_path / "data", shapes=True)
    proc = gripcell(*args, "--data", str(tmp_path / "data"), "--json", env=env)
    assert proc.returncode == 0, proc.stderr
    after = json.loads((weights / "manifest.json").read_text())
    assert after["grippers"]["origami3"]["train_on"] == "round+flat+fragile+shapes"
    assert after["grippers"]["origami2"] == before["grippers"]["origami2"]  # the other design as it was shipped
    assert after["files"]["joints_origami3.pt"] != before["files"]["joints_origami3.pt"]
    assert after["files"]["origripnet_origami2.pt"] == before["files"]["origripnet_origami2.pt"]
    # trained under their own config's folder: a default run of the same spec is neither overwritten nor reused
    kept = tmp_path / "campaign" / "runs" / "epochs-1_min-steps-0_joint-epochs-1_mlp-epochs-1_sensor-jitter"
    assert (kept / "joints_origami3_compact_wide.pt").exists()
    assert not (tmp_path / "campaign" / "runs" / "joints_origami3_compact_wide.pt").exists()
    assert ("gripcell train force --ship --gripper origami3 --train-on round+flat+fragile+shapes --sensor-jitter "
            "--data data/force") in after["commands"]
    assert set(after["quick"]) == {"origami3", "origami2"}
