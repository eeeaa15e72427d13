"""Table III's protocol through the loop's contact detector.

Table III (`gripcell eval force`) trains on the flat objects on the black background and scores contact on their
held-out episodes, declared per frame by hysteresis on the raw network's estimate. The loop declares contact
otherwise: on the Kalman-filtered force together with the joints' deflection from their free rest angles (the
keypoints fitted to the finger chain, `perception/force/observer.py`). Here Table III's own Img+P+J network, the
one `eval force` trains (reloaded from `reports/force/runs` when it was trained on the same data, else trained now),
is replayed through that pipeline (`app.force.estimators.replay`) on the same episodes, with a noise model measured
on its own validation episodes, and scored as Table III scores (`metrics.contact_scores`), the mean of both designs.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # training's config: imported where the campaign runs
    from perception.force.train import TrainConfig

GRIPPERS = ("origami3", "origami2")
VARIANT = "img+p+j"
ROWS = ("network (raw, Table III's hysteresis)", "origripnet (filtered, the loop's contact)",
        "physics (filtered, the loop's contact)", "fused (filtered, the loop's contact)")


def table3_loop(data: Path, runs_out: Path, log: Callable[[str], None], limit: int = 0,
                cfg: TrainConfig | None = None) -> dict:
    """Each row's Table III scores (recall on gripping and releasing, false contacts), the mean of both designs, with
    each design's own under `per_gripper`. runs_out: the campaign's folder (its networks in `runs/`, as `eval force`
    keeps them); limit: at most this many episodes a design (0: all); cfg: the training's (`eval force`'s default)."""
    from app.force.campaign import Campaign, RunSpec, episode_mask
    from app.force.estimators import camera_mount, replay
    from perception.force.metrics import contact_flags, contact_scores
    from perception.force.origripnet import physics_noise
    from perception.force.train import TrainConfig
    from sim_cell.grippers import make_gripper

    c = Campaign(data, runs_out, cfg or TrainConfig(), log)
    per: dict[str, dict] = {}
    for g in GRIPPERS:
        spec = RunSpec(g, VARIANT, "flat", "black")
        net = _network(c, spec, episode_mask)
        test = c.gripper(g).test
        chosen = np.unique(test.episode[episode_mask(test, ("flat",), "black")])
        chosen = chosen[:limit] if limit else chosen
        log(f"calibrate force: {g}: Table III's {len(chosen)} flat, black test episodes through the loop's pipeline")
        true, flags, ids = [], {r: [] for r in ROWS}, []
        for k, i in enumerate(chosen):
            arrays = c.dataset.load(test.episodes[i])
            r = replay(arrays, make_gripper(g).spec, net, camera_mount(g), c.dataset.frame_hz, physics_noise(g))
            true.append(arrays["contact"].astype(bool))
            ids.append(np.full(len(r.true_n), k))
            raw = contact_flags(r.network_n, np.zeros(len(r.true_n)))
            for row, got in zip(ROWS, (raw, r.contact["origripnet"], r.contact["physics"], r.contact["fused"])):
                flags[row].append(got)
        episode = np.concatenate(ids)
        per[g] = {row: contact_scores(np.concatenate(true), np.concatenate(f), episode, c.dataset.frame_hz)
                  for row, f in flags.items()}
    return {row: {k: float(np.mean([per[g][row][k] for g in GRIPPERS])) for k in per[GRIPPERS[0]][row]}
            for row in ROWS} | {"per_gripper": per, "run": RunSpec(GRIPPERS[0], VARIANT, "flat", "black").key}


def _network(c, spec, episode_mask):  # noqa: ANN001, ANN202 - a Campaign, a RunSpec, its mask; an OriGripNet
    """Table III's trained networks as the loop's OriGripNet (eager torch), with the noise model the loop's filter
    and margin read, measured on the run's own validation episodes (flat, black) as a shipped network's is."""
    from app.force.shipped import noise_model
    from perception.force.metrics import jitter_model, steady
    from perception.force.origripnet import OriGripNet

    val = c.gripper(spec.gripper).val
    pred, frames = c.predict(spec, "val", episode_mask(val, ("flat",), "black"))
    pairs = [(pred[frames.episode == e], frames.force[frames.episode == e]) for e in np.unique(frames.episode)]
    kept = [steady(t) for _, t in pairs]
    noise = noise_model(np.concatenate([p[k] for (p, _), k in zip(pairs, kept)]),
                        np.concatenate([t[k] for (_, t), k in zip(pairs, kept)]))
    force = c.force_net(spec)
    return OriGripNet(float(np.mean((pred - frames.force) ** 2)), force.preset.image_px, tuple(noise["noise_edges_n"]),
                      tuple(noise["noise_sigma_n"]), None, tuple(jitter_model(pairs)),
                      joints=c.joint_nets[(spec.gripper, spec.preset)], force=force)
