"""`gripcell calibrate force`: the physics estimate's error model, and every estimator of the loop on unseen objects.

1. On the held-out (test split) episodes of every trained-on object (the test objects, the fragile suite, the
   shapes), the shipped networks and the loop's pipeline are replayed (`app.force.estimators`): the joint
   network's keypoint error and the physics estimate's RMS error per bin of its own value are its noise model,
   written to the weights' manifest (`grippers.<design>.physics`), where the `fused` and `physics` sources read it.
   On the same replays, the network's frame-to-frame error per bin of its estimate (the change of its error between
   steady frames), on the held-out episodes of the split its whole error was measured on at shipping, is written
   beside that whole error (`grippers.<design>.noise_jitter_sigma_n`): the Kalman filter weighs a frame by it. The
   data's frames are 15 a second, the loop's 30; a frame's own noise, independent of the last's, is the same at both.
2. On the unseen objects (cylinder, sphere, cup), never trained on, Table IV's measures (MSE, MAE, MAPE) for the
   network's raw estimate and for the filtered estimate of each source (origripnet, physics, fused), with their
   contact scores (Table III's), and a figure of each estimator's error against the true force.
3. Where the data set holds the real world's episodes (`collect force --world real`), the network's whole error per
   bin on them beside the clean cell's: whether the margin its shipped noise model sets holds on the real world's
   camera; and on the same grips collected again from their seeds in the clean cell's camera and table, which part
   of that error is the camera's. They are measured only; no model is fitted to them. Steps 1 and 2 read the clean
   cell's episodes.
4. Table III's protocol (the flat objects on the black background) through the loop's contact detector, beside the
   raw hysteresis Table III scores: `app/force/loop_contact.py` (it trains Table III's Img+P+J networks into
   OUT/runs, as `eval force` does, where they are not there on the same data).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from app.errors import EXIT_OK, BadInput
from app.machine import machine
from app.verbs import int_in
from perception.force.metrics import NOISE_EDGES_N, jitter_model, mape_by_force, rms_per_bin, steady_frames

if TYPE_CHECKING:  # the replay loads the cell and the networks: imported where it runs, not at the command line's start
    from app.force.estimators import Replay
    from perception.force.dataset import Episode, ForceDataset
    from perception.force.origripnet import OriGripNet

GRIPPERS = ("origami3", "origami2")
COMMAND = "gripcell calibrate force --data data/force"
PLACED_PX = 1.5  # a keypoint this close to its marker found it (px); its heat map's spread is a seen one's


def add_force_options(cal: argparse.ArgumentParser) -> None:
    """Options of the `force` target on the `calibrate` verb."""
    cal.add_argument("--data", type=Path, default=Path("data/force"), help="force: the data set (gripcell collect force)")
    cal.add_argument("--episodes", type=int_in(0, 1_000_000), default=0,
                     help="force: at most N episodes per design and set (0: all); Table III's networks, trained "
                          "where OUT/runs lacks them on this data, still train on every episode of their protocol")


def physics_noise_model(r: Replay) -> dict:
    """The physics estimate's RMS error (N) per bin of its own value, the keypoints' RMS error per axis (px), and per
    keypoint the heat-map spread above which it saw no marker: the 99th percentile of the spreads of keypoints that
    found theirs (within PLACED_PX); and the median spread above which the frame shows no joints (the monitor's
    occlusion fault): the 99.5th percentile of it over frames whose keypoints found their markers."""
    ok = np.isfinite(r.physics_n)
    sigma = rms_per_bin(r.physics_n[ok] - r.true_n[ok], r.physics_n[ok])
    placed = r.keypoint_err_px < PLACED_PX  # (N, K): the keypoints that found their marker
    spread_max = [float(np.percentile(r.spreads[placed[:, k], k], 99)) if placed[:, k].sum() >= 10 else 1.0
                  for k in range(r.spreads.shape[1])]
    clear = np.median(r.spreads, axis=1)[r.keypoint_px < PLACED_PX]  # frames whose keypoints found their markers
    return {"keypoint_sigma_px": float(np.sqrt(np.mean(r.keypoint_err_px**2) / 2.0)),
            "occlusion_spread": float(np.percentile(clear, 99.5)) if len(clear) >= 100 else None,
            "noise_edges_n": list(NOISE_EDGES_N), "noise_sigma_n": sigma,
            "keypoint_spread_max": spread_max, "frames": int(ok.sum())}


def rows(r: Replay, frame_hz: float, episode: np.ndarray) -> dict:
    """Table IV's measures (and Table III's contact scores) for the raw network and each source's filtered estimate."""
    from app.force.estimators import FUSIONS
    from perception.force import metrics
    from perception.force.dataset import CONTACT_FORCE_N

    true = r.true_n
    out = {"network (raw, Img+P+J)": metrics.errors(true, r.network_n)}
    ok = np.isfinite(r.physics_n)
    out["physics (raw, per frame)"] = metrics.errors(true[ok], r.physics_n[ok]) | {"coverage": float(ok.mean())}
    out["fused (per frame)"] = metrics.errors(true, r.fused_n)
    out["physics from the true markers (the model alone)"] = metrics.errors(true, r.physics_true_n)
    for name in FUSIONS:
        out[f"{name} (filtered)"] = metrics.errors(true, r.filtered_n[name]) | metrics.contact_scores(
            true > CONTACT_FORCE_N, r.contact[name], episode, frame_hz)
    return out


def _episodes(dataset: ForceDataset, gripper: str, held_out: bool, limit: int, world: str = "clean") -> list:
    from perception.force.dataset import split_of

    eps = dataset.select(gripper=gripper, world=world)
    if held_out:
        eps = [e for e in eps if e.meta["category"] != "unseen" and split_of(e.id) == "test"]
    else:
        eps = [e for e in eps if e.meta["category"] == "unseen"]
    return eps[:limit] if limit else eps


def _network_on(dataset: ForceDataset, net, episode, known: dict) -> tuple[np.ndarray, np.ndarray]:  # noqa: ANN001
    """The network's estimate and the true force (N) per frame of an episode: as replayed before where `known` holds
    it (episode id -> the pair), else estimated now."""
    if episode.id in known:
        return known[episode.id]
    a = dataset.load(episode)
    return _estimates(net, a), a["force_n"]


def real_world_error(dataset: ForceDataset, limit: int, log, known: dict[str, dict] | None = None) -> dict:  # noqa: ANN001
    """The shipped network's RMS error (N) per bin of its estimate, measured as its shipped noise model is
    (`shipped.noise_model` over steady frames of held-out episodes), on the real world's frames (`collect force
    --world real`) beside the clean cell's of the same suites: whether the margin that noise model sets holds on
    the real world's camera; and on the same grips collected again from their seeds in the clean camera and table
    (`real_camera_clean`), which part of it is the camera's. Per design with real-world episodes; {} without. known:
    per design, episode id -> (estimate, true force) already replayed (step 1's held-out episodes), not estimated
    again."""
    from perception.force.origripnet import load_shipped

    out = {}
    for g in GRIPPERS:
        real = _episodes(dataset, g, True, limit, "real")
        if not real:
            continue
        categories = {e.meta["category"] for e in real}
        net, row = load_shipped(g), {}
        clean = [e for e in _episodes(dataset, g, True, 0) if e.meta["category"] in categories]
        pairs = {}
        for world, eps in (("clean", clean[:limit] if limit else clean), ("real", real)):
            log(f"calibrate force: {g}: the network on {len(eps)} held-out {world} episodes of {', '.join(sorted(categories))}")
            pairs[world] = [_network_on(dataset, net, e, (known or {}).get(g, {})) for e in eps]
            row[world] = _error_row(pairs[world])
        log(f"calibrate force: {g}: the same {len(real)} real-world grips again, in the clean cell's camera and table")
        again = [_camera_removed(net, e, stored) for e, (_, stored) in zip(real, pairs["real"])]
        row["real_camera_clean"] = _error_row([(p, t) for p, t, _ in again]) | {
            "true_force_rms_off_n": float(np.sqrt(np.mean([d * d for _, _, d in again])))}
        out[g] = row | {"categories": sorted(categories)}
    return out


def _error_row(pairs: list[tuple[np.ndarray, np.ndarray]]) -> dict:
    """Episodes' (estimate, true force) pairs (N) as a row: the RMS error per bin of the estimate on steady frames."""
    from app.force.shipped import noise_model

    pred, true = steady_frames(pairs)
    return {"episodes": len(pairs), "frames": len(pred), "sigma_n": noise_model(pred, true)["noise_sigma_n"]}


def _estimates(net: OriGripNet, arrays: dict[str, np.ndarray]) -> np.ndarray:
    """The network's force estimate (N) on every frame of an episode's arrays."""
    return np.array([net.estimate(im, float(p))[0] for im, p in zip(arrays["rgb"], arrays["pressure_pa"])])


def _camera_removed(net: OriGripNet, episode: Episode, stored: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """A real-world episode collected again with the clean cell's wrist camera and table: its seed gives the same grip,
    only the frames differ. The network's estimate and the true force (N) per frame, and how far that true force is
    from the stored episode's (`stored`, N per frame), RMS (N; the load cell's own noise where the grip is the same):
    which part of the real world's error is its camera's."""
    from app.force.collect import EpisodeSpec, run_episode

    again = run_episode(EpisodeSpec.of(episode.meta))
    n = min(len(stored), len(again["force_n"]))
    return _estimates(net, again), again["force_n"], float(np.sqrt(np.mean((stored[:n] - again["force_n"][:n]) ** 2)))


def calibrate_force(data: Path, out: Path, weights_dir: Path | None, write: bool, limit: int = 0,
                    log=lambda s: print(s, file=sys.stderr)) -> dict:  # noqa: ANN001
    """Measure, record (unless not `write`) and report; see the module's docstring."""
    from app.force.estimators import concat, replay_episodes
    from app.force.loop_contact import table3_loop
    from perception.force.dataset import ForceDataset
    from perception.force.origripnet import WEIGHTS_DIR, read_manifest
    from perception.force.physics import PhysicsNoise

    weights_dir = weights_dir or WEIGHTS_DIR
    start, dataset, manifest = time.perf_counter(), ForceDataset(data), read_manifest(weights_dir)
    report: dict = {"machine": machine(), "command": COMMAND, "noise": {}, "jitter": {}, "table4": {}, "per_gripper": {},
                    "keypoint_px_unseen_by_design": {}}
    unseen_all, episode_ids, known, models = [], [], {}, {}
    for g in GRIPPERS:
        held = _episodes(dataset, g, True, limit)
        if not held:
            raise BadInput(f"{data}: no held-out episodes of {g} (run gripcell collect force)")
        log(f"calibrate force: {g}: {len(held)} held-out episodes for the physics noise model")
        replays = replay_episodes(dataset, held, g, PhysicsNoise(), log)
        known[g] = {e.id: (r.network_n, r.true_n.astype(np.float32)) for e, r in zip(held, replays)}  # the shards'
        # float32 forces, as a shard read again gives them
        noise = physics_noise_model(concat(replays))
        report["noise"][g] = noise
        report["jitter"][g] = network_jitter(held, replays, manifest["grippers"][g])
        model = PhysicsNoise(noise["keypoint_sigma_px"], tuple(noise["noise_edges_n"]), tuple(noise["noise_sigma_n"]),
                             spread_max=tuple(noise["keypoint_spread_max"]))
        models[g] = model
        unseen = _episodes(dataset, g, False, limit)
        log(f"calibrate force: {g}: {len(unseen)} unseen-object episodes for Table IV")
        replays = replay_episodes(dataset, unseen, g, model, log, noise["occlusion_spread"],  # as measured just now:
                                  report["jitter"][g]["noise_jitter_sigma_n"])  # the manifest may not hold them yet
        ids = np.concatenate([np.full(len(r.true_n), len(episode_ids) + k) for k, r in enumerate(replays)])
        episode_ids.extend(e.id for e in unseen)
        design = concat(replays)
        report["per_gripper"][g] = rows(design, dataset.frame_hz, ids)
        report["keypoint_px_unseen_by_design"][g] = float(design.keypoint_px.mean())
        unseen_all.append((design, ids))
    report["real_world"] = real_world_error(dataset, limit, log, known)
    report["table3_loop"] = table3_loop(data, out, models, log, limit)
    joined = concat([r for r, _ in unseen_all])
    report["table4"] = rows(joined, dataset.frame_hz, np.concatenate([i for _, i in unseen_all]))
    report["keypoint_px_unseen"] = float(joined.keypoint_px.mean())
    report["mape_by_force"] = mape_by_force(joined.true_n, joined.network_n)
    report["seconds"] = time.perf_counter() - start
    if write:
        _record(weights_dir, manifest, report["noise"], report["jitter"])
    out.mkdir(parents=True, exist_ok=True)
    (out / "estimators.json").write_text(json.dumps(report, indent=1))
    (out / "estimators.md").write_text(markdown(report))
    _figure(joined, out / "estimators_error.png")
    return report


def network_jitter(held: list, replays: list[Replay], entry: dict) -> dict:
    """The network's frame-to-frame error per bin (N), on the held-out episodes of the split its noise model was
    measured on at shipping (`noise_split`: the fragile suite's, or the test objects'); BadInput if the manifest's
    bins are not these or the episodes hold too few steady frames (`--episodes` too small)."""
    if tuple(entry.get("noise_edges_n", NOISE_EDGES_N)) != NOISE_EDGES_N:
        raise BadInput(f"the shipped noise model's bins {entry['noise_edges_n']} are not {list(NOISE_EDGES_N)}")
    category = "fragile" if entry.get("noise_split") == "fragile_test" else "test"
    pairs = [(r.network_n, r.true_n) for e, r in zip(held, replays) if e.meta["category"] == category]
    sigma = jitter_model(pairs)
    if not sigma:
        raise BadInput(f"too few steady held-out {category} frames ({len(pairs)} episodes) for the network's "
                       "frame-to-frame error: collect them, or raise --episodes")
    return {"noise_jitter_sigma_n": sigma, "episodes": len(pairs), "category": category}


def _record(weights_dir: Path, manifest: dict, noise: dict, jitter: dict) -> None:
    for g, model in noise.items():
        manifest["grippers"][g]["physics"] = model
        manifest["grippers"][g]["noise_jitter_sigma_n"] = jitter[g]["noise_jitter_sigma_n"]
    if COMMAND not in manifest["commands"]:
        manifest["commands"].append(COMMAND)
    (weights_dir / "manifest.json").write_text(json.dumps(manifest, indent=1))


def markdown(report: dict) -> str:
    lines = [f"# The loop's force estimators on the unseen objects ({report['machine']})", "",
             f"`{report['command']}`, {report['seconds']:.0f} s. Table IV's measures over every frame of the unseen "
             "objects' episodes (cylinder, sphere, cup; both designs), MAPE with |Y| floored at 0.05 N; contact against "
             f"the data set's 0.1 N. The joint networks' keypoints are {report['keypoint_px_unseen']:.2f} px off there"
             + "".join(f"; {g} {px:.2f} px" for g, px in report.get("keypoint_px_unseen_by_design", {}).items()) + ".",
             "", "| estimator | MSE (N²) | MAE (N) | MAPE (%) | false contacts | recall grip / release |",
             "|---|---|---|---|---|---|"]
    for name, r in report["table4"].items():
        contact = (f"{100 * r['false_contact_rate']:.1f} % | {100 * r['recall_grip']:.1f} / {100 * r['recall_release']:.1f} %"
                   if "recall_grip" in r else "| ")
        lines.append(f"| {name} | {r['mse']:.4f} | {r['mae']:.3f} | {r['mape']:.1f} | {contact} |")
    lines += ["", "Where the raw network's MAPE comes from, by the frame's true force:", "",
              "| true force (N) | frames | their MAPE (%) | share of the MAPE | mean error (N) |", "|---|---|---|---|---|"]
    for b in report.get("mape_by_force", []):
        lines.append(f"| {b['from_n']:g} to {b['to_n']:g} | {100 * b['frames']:.1f} % | {b['mape']:.1f} | "
                     f"{100 * b['share']:.0f} % | {b['mean_error_n']:+.3f} |")
    lines += ["", "The physics estimate's noise model (held-out episodes of the trained-on objects, recorded in the "
              "weights' manifest):", "", "| design | keypoint σ (px) | RMS error per bin of the estimate (N) |", "|---|---|---|"]
    for g, n in report["noise"].items():
        bins = ", ".join(f"≥{e:g}: {s:.2f}" for e, s in zip(n["noise_edges_n"], n["noise_sigma_n"]))
        lines.append(f"| {g} | {n['keypoint_sigma_px']:.2f} | {bins} |")
    lines += ["", "The network's error, its frame-to-frame part (the Kalman filter weighs a frame by it; the rest, a bias that "
              "lasts the grasp, stays in the reported variance), on the held-out episodes its noise model was "
              "measured on at shipping:", "", "| design | episodes | frame-to-frame RMS per bin of the estimate (N) |",
              "|---|---|---|"]
    for g, j in report.get("jitter", {}).items():
        bins = ", ".join(f"≥{e:g}: {s:.3f}" for e, s in zip(NOISE_EDGES_N, j["noise_jitter_sigma_n"]))
        lines.append(f"| {g} | {j['episodes']} ({j['category']}) | {bins} |")
    if report.get("real_world"):
        lines += ["", "The network's whole error on the real world's wrist camera (`collect force --world real`: read noise, "
                  "exposure, a grained table) beside the clean cell's, held-out episodes of the same suites, steady frames, "
                  "as its shipped noise model (the margin's) is measured:", "",
                  "| design | world | episodes | frames | RMS per bin of the estimate (N) |", "|---|---|---|---|---|"]
        names = {"clean": "clean", "real": "real", "real_camera_clean": "real, the same grips in the clean camera"}
        for g, row in report["real_world"].items():
            for world, name in names.items():
                if world not in row:  # a report written before the row was measured
                    continue
                w = row[world]
                bins = ", ".join(f"≥{e:g}: {s:.3f}" for e, s in zip(NOISE_EDGES_N, w["sigma_n"]))
                lines.append(f"| {g} | {name} | {w['episodes']} | {w['frames']} | {bins} |")
        off = [row["real_camera_clean"]["true_force_rms_off_n"] for row in report["real_world"].values()
               if "true_force_rms_off_n" in row.get("real_camera_clean", {})]
        if off:
            lines += ["", "The row of the same grips in the clean camera is each design's real-world episodes collected "
                      "again from their seeds in the clean cell's camera and table: other frames of the same grips (their "
                      f"true forces {max(off):.4f} N RMS from the stored ones'). Where it reads as the real row, the real "
                      "world's error is the grips' own (the network's bias on those objects and poses), not its camera's."]
    if report.get("table3_loop"):
        lines += _table3_lines(report["table3_loop"])
    return "\n".join(lines) + "\n"


def _table3_lines(t: dict) -> list[str]:
    """Table III's protocol through the loop's contact detector (`app/force/loop_contact.py`), as markdown lines."""
    from app.force.loop_contact import ROWS, VARIANT
    from app.force.report import SEED_TABLE3

    seed = np.mean(SEED_TABLE3[VARIANT])
    lines = ["", "Table III's protocol through the loop's contact detector: its own Img+P+J networks (trained on the flat "
             "objects on the black background, as `eval force` trains them), their held-out episodes replayed through "
             f"the loop's pipeline; the mean of both designs (the seed's recall avg: {seed:.1f} %):", "",
             f"| estimator | recall grip / release (%) | false contacts (%) | {' / '.join(GRIPPERS)} false contacts (%) |",
             "|---|---|---|---|"]
    for row in ROWS:
        r = t[row]
        per = " / ".join(f"{100 * t['per_gripper'][g][row]['false_contact_rate']:.1f}" for g in GRIPPERS)
        lines.append(f"| {row} | {100 * r['recall_grip']:.1f} / {100 * r['recall_release']:.1f} | "
                     f"{100 * r['false_contact_rate']:.1f} | {per} |")
    return lines


def _figure(r: Replay, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    edges = np.array([0, 0.05, 0.1, 0.2, 0.3, 0.5, 1, 2, 4, 8, 16])
    mid = np.sqrt(np.maximum(edges[:-1], 0.02) * edges[1:])
    fig, ax = plt.subplots(figsize=(7, 4))
    series = {"network (raw)": r.network_n, "physics (raw)": r.physics_n, "fused (per frame)": r.fused_n}
    series |= {f"{k} (filtered)": v for k, v in r.filtered_n.items()}
    for name, pred in series.items():
        rmse = []
        for lo, hi in zip(edges[:-1], edges[1:]):
            m = (r.true_n >= lo) & (r.true_n < hi) & np.isfinite(pred)
            rmse.append(np.sqrt(np.mean((pred[m] - r.true_n[m]) ** 2)) if m.sum() >= 10 else np.nan)
        ax.plot(mid, rmse, marker="o", label=name)
    ax.set(xscale="log", yscale="log", xlabel="true grip force (N)", ylabel="RMS error (N)",
           title="Force estimators on the unseen objects, by true force")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def calibrate_force_command(args: argparse.Namespace) -> int:
    """`gripcell calibrate force`: see the module's docstring."""
    from perception.force.dataset import DatasetError
    from perception.force.errors import WeightsError

    out = args.out or Path("reports/force")
    try:
        report = calibrate_force(args.data, out, None, args.write, args.episodes)
    except (DatasetError, WeightsError) as err:
        raise BadInput(str(err)) from None
    if args.json:
        print(json.dumps(report))
    else:
        print(markdown(report))
        print(f"report in {out}/estimators.md, .json, _error.png; "
              f"{'noise model recorded in the manifest' if args.write else 'manifest left as it was (--dry-run)'}")
    return EXIT_OK
