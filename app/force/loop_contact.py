"""Table III's protocol through the loop's contact detector.

Table III (`gripcell eval force`) trains on the flat objects on the black background and scores contact on their
held-out episodes, declared per frame by hysteresis on the raw network's estimate. The loop declares contact
otherwise: on the Kalman-filtered force together with the joints' deflection from their free rest angles (the
keypoints fitted to the finger chain, `perception/force/observer.py`). Here Table III's own Img+P+J network, the
one `eval force` trains (reloaded from OUT/runs when it was trained on the same data, else trained now), is replayed
through that pipeline (`app.force.estimators.replay`) on the same episodes, with a noise model measured on its own
validation episodes, and scored as Table III scores (`metrics.contact_scores`), the mean of both designs.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from perception.force.dataset import DatasetError

if TYPE_CHECKING:  # the campaign trains: imported where it runs
    from app.force.campaign import Campaign, RunSpec
    from perception.force.origripnet import OriGripNet
    from perception.force.physics import PhysicsNoise
    from perception.force.train import TrainConfig

VARIANT = "img+p+j"
ROWS = ("network (raw, Table III's hysteresis)", "origripnet (filtered, the loop's contact)",
        "physics (filtered, the loop's contact)", "fused (filtered, the loop's contact)")


def table3_loop(data: Path, runs_out: Path, physics: dict[str, PhysicsNoise], log: Callable[[str], None],
                limit: int = 0, cfg: TrainConfig | None = None) -> dict:
    """Each row's Table III scores (recall on gripping and releasing, false contacts), the mean of both designs as
    Table III takes it, with each design's own under `per_gripper`. runs_out: the campaign's folder (its networks in
    `runs/`, as `eval force` keeps them); physics: each design's physics noise model (calibrate's, measured now);
    limit: at most this many episodes a design (0: all); cfg: the training's (`eval force`'s default)."""
    from app.force.campaign import GRIPPERS, Campaign, RunSpec
    from perception.force.train import TrainConfig

    c = Campaign(data, runs_out, cfg or TrainConfig(), log)
    per = {g: _design(c, RunSpec(g, VARIANT, "flat", "black"), physics[g], limit, log) for g in GRIPPERS}
    mean = {row: {k: float(np.nanmean([per[g][row][k] for g in GRIPPERS])) for k in per[GRIPPERS[0]][row]}
            for row in ROWS}
    return mean | {"per_gripper": per, "runs": [RunSpec(g, VARIANT, "flat", "black").key for g in GRIPPERS]}


def _design(c: Campaign, spec: RunSpec, physics: PhysicsNoise, limit: int, log: Callable[[str], None]) -> dict:
    """One design's rows: its flat, black test episodes replayed through the loop's pipeline, scored per row."""
    from app.force.campaign import episode_mask
    from app.force.estimators import camera_mount, replay
    from perception.force.metrics import contact_flags, contact_scores
    from sim_cell.grippers import make_gripper

    test = c.gripper(spec.gripper).test
    chosen = np.unique(test.episode[episode_mask(test, ("flat",), "black")])
    if not len(chosen):
        raise DatasetError(f"{c.dataset.root}: no held-out {spec.gripper} episodes of the flat test objects on black "
                           "(Table III's protocol): collect them with gripcell collect force")
    net, gripper, mount = _network(c, spec), make_gripper(spec.gripper).spec, camera_mount(spec.gripper)
    chosen = chosen[:limit] if limit else chosen
    log(f"calibrate force: {spec.gripper}: Table III's {len(chosen)} flat, black test episodes through the loop's pipeline")
    true, flags, ids = [], {row: [] for row in ROWS}, []
    for k, i in enumerate(chosen):
        arrays = c.dataset.load(test.episodes[i])
        r = replay(arrays, gripper, net, mount, c.dataset.frame_hz, physics)
        true.append(arrays["contact"].astype(bool))
        ids.append(np.full(len(r.true_n), k))
        raw = contact_flags(r.network_n, np.zeros(len(r.true_n)))
        for row, got in zip(ROWS, (raw, r.contact["origripnet"], r.contact["physics"], r.contact["fused"])):
            flags[row].append(got)
    episode = np.concatenate(ids)
    return {row: contact_scores(np.concatenate(true), np.concatenate(f), episode, c.dataset.frame_hz)
            for row, f in flags.items()}


def _network(c: Campaign, spec: RunSpec) -> OriGripNet:
    """Table III's trained networks as the loop's OriGripNet (eager torch), with the noise model the loop's filter
    and margin read, its whole error and frame-to-frame part per bin, measured on the run's own validation episodes
    (flat, black; a shipped network's are measured on its held-out ones, which Table III scores here)."""
    from app.force.campaign import episode_mask
    from app.force.shipped import noise_model
    from perception.force.metrics import jitter_model, steady_frames
    from perception.force.origripnet import OriGripNet

    val = c.gripper(spec.gripper).val
    pred, frames = c.predict(spec, "val", episode_mask(val, ("flat",), "black"))
    pairs = [(pred[frames.episode == e], frames.force[frames.episode == e]) for e in np.unique(frames.episode)]
    noise, force = noise_model(*steady_frames(pairs)), c.force_net(spec)
    return OriGripNet(variance_n2=float(np.mean((pred - frames.force) ** 2)), image_px=force.preset.image_px,
                      noise_edges_n=tuple(noise["noise_edges_n"]), noise_sigma_n=tuple(noise["noise_sigma_n"]),
                      spread_max=None,  # the shipped design's clear-view spread is its own joint network's: the
                      # monitor's default level judges this one's heat maps
                      noise_jitter_sigma_n=tuple(jitter_model(pairs)),  # () with too few frames: the whole error
                      joints=c.joint_nets[(spec.gripper, spec.preset)], force=force)
