"""The shipped OriGripNet weights: copied from a campaign with their quick held-out set, and the quick check."""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from app.force.campaign import GRIPPERS, Campaign, RunSpec
from perception.force import metrics
from perception.force.dataset import sha256_file, split_of
from perception.force.train import Frames, predict_force, predict_joints

SHIP_COMMANDS = ["gripcell collect force --out data/force --workers 2",
                 "gripcell collect force --out data/force --suite fragile --workers 2",
                 "gripcell collect force --out data/force --suite shapes --workers 2",
                 "gripcell eval force --data data/force --out reports/force --ship"]
QUICK_EPISODES = 6  # held-out test-object episodes per gripper in the quick set, beside one per unseen object
QUICK_FRAGILE_EPISODES = 8  # ... and held-out fragile-suite episodes, where the gripper has them
SHIP_TRAIN_ON = {"origami3": "round+flat+fragile+shapes", "origami2": "round+flat+shapes"}  # origami3 grips the
# fragile suite: trained on it, the test objects and the shapes suite, with its joint network on the same frames
# (2026-12-24; README); origami2 on the test objects and the shapes suite, its joint network too (2026-12-25).
# With --sensor-jitter as well it was tried and not shipped (the cream puff broke 3 of 3; README)


def _quick_episodes(c: Campaign, g: str) -> list:
    from app.force.collect import PROFILES, UNSEEN_OBJECTS

    def clean(category: str) -> list:  # the real world's episodes judge, never the reference
        return c.dataset.select(gripper=g, category=category, world="clean")

    test = [e for e in clean("test") if split_of(e.id) == "test"]
    picked = [next(e for e in test if e.meta["profile"] == p) for p in PROFILES][:QUICK_EPISODES]
    picked += [e for e in test if e not in picked][: QUICK_EPISODES - len(picked)]
    unseen = clean("unseen")
    picked += [next(e for e in unseen if e.meta["object"] == o) for o in UNSEEN_OBJECTS]
    fragile = [e for e in clean("fragile") if split_of(e.id) == "test"]
    return picked + fragile[:QUICK_FRAGILE_EPISODES]


def noise_model(pred: np.ndarray, true: np.ndarray) -> dict:
    """The estimate's RMS error (N) per bin of the estimate itself: the force observer's measurement noise."""
    return {"noise_edges_n": list(metrics.NOISE_EDGES_N), "noise_sigma_n": metrics.rms_per_bin(pred - true, pred)}


def _held_out_noise(c: Campaign, spec: RunSpec) -> dict:
    """The noise model of a shipped network where the force-limited controller uses it: the fragile suite's
    held-out frames (the test objects' where a design has none), in steady grips (force changed < 0.05 N
    since the last frame). Fast transients are the Kalman filter's motion model's to follow."""
    data = c.gripper(spec.gripper, spec.preset)
    split = "fragile_test" if len(data.fragile_test) else "test"
    pred, frames = c.predict(spec, split)
    steady = np.ones(len(frames), bool)
    for ep in np.unique(frames.episode):
        idx = np.flatnonzero(frames.episode == ep)
        steady[idx] = metrics.steady(frames.force[idx])
    return noise_model(pred[steady], frames.force[steady]) | {"noise_frames": int(steady.sum()), "noise_split": split}



def _write_quick_set(c: Campaign, dest: Path) -> None:
    """quick_set.npz: per gripper (keys `<gripper>__<array>`), the shards' arrays of its quick episodes."""
    arrays, names = {}, []
    for g in GRIPPERS:
        parts: dict[str, list] = {k: [] for k in ("rgb", "pressure_pa", "force_n", "contact", "keypoints_px", "episode")}
        for ep in _quick_episodes(c, g):
            a = c.dataset.load(ep)
            for k in ("rgb", "pressure_pa", "force_n", "contact", "keypoints_px"):
                parts[k].append(a[k])
            parts["episode"].append(np.full(ep.frames, len(names)))
            names.append(ep.id)
        arrays |= {f"{g}__{k}": np.concatenate(v) for k, v in parts.items()}
    np.savez_compressed(dest / "quick_set.npz", names=np.array(names), grippers=np.array(GRIPPERS), **arrays)


def evaluate_quick(weights_dir: Path) -> dict:
    """The shipped networks' errors on the quick set, per gripper."""
    from app.force.collect import FRAME_HZ
    from perception.force.errors import WeightsError
    from perception.force.origripnet import load_shipped
    from perception.force.preprocess import CAMERA_PX, PRESSURE_SCALE_PA, prepare_image

    path = weights_dir / "quick_set.npz"
    if not path.exists():
        raise WeightsError(f"{path}: the quick held-out set is missing")
    out = {}
    with np.load(path) as q:
        for g in (str(g) for g in q["grippers"]):
            model = load_shipped(g, weights_dir, runtime="torch")
            frames = Frames(np.stack([prepare_image(im, model.image_px) for im in q[f"{g}__rgb"]]),
                            (q[f"{g}__pressure_pa"] / PRESSURE_SCALE_PA).astype(np.float32),
                            (q[f"{g}__keypoints_px"] / CAMERA_PX).astype(np.float32), q[f"{g}__force_n"],
                            q[f"{g}__contact"], q[f"{g}__episode"], [])
            jhat = predict_joints(model.joints, frames)
            pred = predict_force(model.force, frames, jhat)
            row = metrics.errors(frames.force, pred)
            flags = metrics.contact_flags(pred, frames.episode)
            row |= metrics.contact_scores(frames.contact, flags, frames.episode, FRAME_HZ)
            row["joint_px"] = float(np.linalg.norm((jhat - frames.joints) * CAMERA_PX, axis=-1).mean())
            out[g] = row
    return out


def ship(c: Campaign, dest: Path, commands: list[str] = SHIP_COMMANDS, designs: tuple[str, ...] = GRIPPERS,
         train_on: dict[str, str] | None = None) -> dict:
    """Copy the compact OriGripNet of each design in `designs` into `dest` (the others' entries stay as shipped),
    with the quick set of every design and its metrics, and the ONNX graphs the loop runs."""
    import shutil

    from perception.force.export import export_onnx

    dest.mkdir(parents=True, exist_ok=True)
    old = json.loads((dest / "manifest.json").read_text()) if (dest / "manifest.json").exists() else {}
    manifest: dict = {"commands": commands, "grippers": {g: e for g, e in old.get("grippers", {}).items()
                                                         if g not in designs and g in GRIPPERS}, "files": {}}
    for g in designs:
        spec = RunSpec(g, "img+p+j", (train_on or SHIP_TRAIN_ON)[g])
        c.force_net(spec)
        files = {"force": f"origripnet_{g}.pt", "joints": f"joints_{g}.pt"}
        shutil.copyfile(c.runs / f"{spec.key}.pt", dest / files["force"])
        shutil.copyfile(c.joints_path(spec), dest / files["joints"])
        manifest["grippers"][g] = files | {"campaign": c.run_metrics(spec), "train_on": spec.train_on} | \
            _held_out_noise(c, spec)
    _write_quick_set(c, dest)
    for name in sorted(p.name for p in dest.iterdir() if p.suffix in (".pt", ".npz")):
        manifest["files"][name] = sha256_file(dest / name)
    (dest / "manifest.json").write_text(json.dumps(manifest, indent=1))
    export_onnx(dest)  # the graph the loop runs, recorded beside the weights
    manifest = json.loads((dest / "manifest.json").read_text())
    manifest["quick"] = evaluate_quick(dest)
    (dest / "manifest.json").write_text(json.dumps(manifest, indent=1))
    return manifest


QUICK_TOLERANCE = 1e-3  # relative (and absolute, for zero) difference allowed from the recorded metrics


def quick_check(weights_dir: Path | None = None) -> dict:
    """Re-measure the shipped weights on the quick set and compare with what the manifest recorded."""
    from perception.force.origripnet import WEIGHTS_DIR, read_manifest

    weights_dir = weights_dir or WEIGHTS_DIR
    start = time.perf_counter()
    recorded = read_manifest(weights_dir).get("quick", {})
    measured = evaluate_quick(weights_dir)
    lines, ok = [], bool(recorded)
    for g, row in measured.items():
        for k in ("mse", "mae", "mape", "recall_grip", "recall_release", "false_contact_rate", "joint_px"):
            want = recorded.get(g, {}).get(k)
            good = want is not None and abs(row[k] - want) <= QUICK_TOLERANCE * max(abs(want), 1.0)
            ok &= good
            lines.append(f"{g} {k:<19} {row[k]:10.4f}  recorded {want if want is None else f'{want:.4f}'}"
                         f"  {'ok' if good else 'MISMATCH'}")
    lines.append(f"quick check {'passed' if ok else 'FAILED'} in {time.perf_counter() - start:.1f} s")
    return {"ok": ok, "measured": measured, "recorded": recorded, "lines": lines}
