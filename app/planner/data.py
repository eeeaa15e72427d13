"""Labels for the grasp planner, from the cell: overhead RGB-D images of objects in random poses, and
rectangles labelled per gripper by trying them (approach, grip, lift, hold).

Training and tuning use only the cell's own shapes (training sizes) and pybullet_data's
random_urdfs 000 to 499; 500 to 699 are the evaluation set and are never labelled here.
Each image is one `.npz` in the output folder, so an interrupted collection resumes.
"""

from __future__ import annotations

import os
import sys
import time
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from app.campaign.engine import run_pool
from perception.grasp.planner import TABLE_RGB

GRIPPER_NAMES = ("jamming", "parallel")
TRAIN_URDFS = range(0, 500)
EVAL_URDFS = range(500, 700)


def urdf_name(index: int) -> str:
    return f"random_urdfs/{index:03d}/{index:03d}.urdf"


URDF_BATCH = 80  # training URDFs are drawn in batches: asking for more keeps the objects already labelled


def training_objects(urdfs: int, seed: int = 0) -> list[str]:
    """The cell's training shapes and `urdfs` objects drawn from random_urdfs 000 to 499.

    Batch k of URDF_BATCH objects is drawn (seed + k) from those not drawn before, so 160 objects are
    the 80 of the first batch and 80 more."""
    from sim_cell.objects.shapes import cell_shapes

    pool, picks = np.array(TRAIN_URDFS), []
    for k in range(int(np.ceil(min(urdfs, len(TRAIN_URDFS)) / URDF_BATCH))):
        rng = np.random.default_rng(seed + k)
        take = rng.choice(pool, size=min(URDF_BATCH, urdfs - len(picks), len(pool)), replace=False)
        picks.extend(int(i) for i in take)
        pool = np.setdiff1d(pool, take)
    return list(cell_shapes("train")) + [urdf_name(i) for i in sorted(picks)]


def evaluation_objects(count: int) -> list[str]:
    """`count` objects spread evenly over random_urdfs 500 to 699, then the cell's evaluation shapes."""
    from sim_cell.objects.shapes import cell_shapes

    idx = np.linspace(EVAL_URDFS.start, EVAL_URDFS.stop - 1, min(count, len(EVAL_URDFS))).round().astype(int)
    return [urdf_name(int(i)) for i in idx] + list(cell_shapes("eval"))


@dataclass(frozen=True)
class LabelJob:
    """One image to label."""

    object: str
    seed: int  # the pose
    trials: dict[str, int]  # rectangles tried per gripper
    hold_s: float  # hold time of a label trial (s)
    out: Path


def _sample(rng: np.random.Generator, cands: list, n: int) -> list:
    """n of the candidates, drawn without replacement (all of them if there are fewer)."""
    return [cands[i] for i in rng.choice(len(cands), min(n, len(cands)), replace=False)]


def label_image(job: LabelJob) -> dict:
    """Render one pose, try `trials` rectangles per gripper, save image, rectangles, outcomes and features."""
    from perception.grasp import planner
    from sim_cell.grasp_trial import GraspTrialCell, TrialConfig

    path = job.out / f"{job.object.replace('/', '_').replace('.urdf', '')}_p{job.seed}.npz"
    redone = None
    if path.exists():
        try:
            read_label_image(path)  # every array read back: zip's checksums catch a damaged or cut-off file
            return {"object": job.object, "seed": job.seed, "skipped": True}
        except ValueError as err:
            redone = str(err)  # a corrupt label file is labelled again, and the progress line says so
            path.unlink()
    rng = np.random.default_rng(job.seed * 7919 + 17)
    rows = []
    with GraspTrialCell(TrialConfig(object=job.object, seed=job.seed)) as cell:
        frame, true_mask = cell.overhead(with_mask=True)
        category = object_category(cell.aabb(), job.object)  # at rest, before any trial moves it
        scene = planner.prepare(frame, TABLE_RGB)
        for g, gripper in enumerate(GRIPPER_NAMES):
            cands = planner.candidates(scene.mask, gripper)
            if not cands:
                continue
            tried = _sample(rng, cands, job.trials[gripper])
            for rect in tried:
                out = cell.try_grasp(gripper, planner.to_grasp(scene, rect, gripper), hold_s=job.hold_s)
                rows.append((g, rect, float(out.held), out.held_s, 1.0))
            # the seed's protocol also adds random rectangles as bad ones, untried
            for rect in _sample(rng, cands, 5):
                rows.append((g, rect, 0.0, 0.0, 0.0))
        rects = [r[1] for r in rows]
    tmp = path.with_name(path.name + ".tmp")  # written aside and renamed: an interrupted run leaves no half file
    with open(tmp, "wb") as f:
        np.savez_compressed(
            f, rgb=frame.rgb, depth=frame.depth, intrinsics=frame.intrinsics,
            pose=np.array([*frame.pose.position, *frame.pose.orientation]), true_mask=true_mask, mask=scene.mask,
            gripper=np.array([r[0] for r in rows], int),
            rects=np.array([[r.cx, r.cy, r.angle_rad, r.width_px, r.height_px] for r in rects]).reshape(-1, 5),
            held=np.array([r[2] for r in rows]), held_s=np.array([r[3] for r in rows]),
            tried=np.array([r[4] for r in rows]),
            object=np.array(job.object), seed=np.array(job.seed), category=np.array(category),
        )
    os.replace(tmp, path)
    tried = [r for r in rows if r[4]]
    return {"object": job.object, "seed": job.seed, "skipped": False, "tried": len(tried), "redone": redone,
            "good": {n: int(sum(r[2] for r in tried if r[0] == g)) for g, n in enumerate(GRIPPER_NAMES)}}


def object_category(aabb: tuple[np.ndarray, np.ndarray], name: str) -> str:
    """The seed's Table I categories, from the object's resting shape (the jamming head is the size standard).

    deformable: articulated (a cable, tongs); flat: under 1.2 cm tall; unstable: taller than 1.3 times its
    narrowest side (tips under a vertical press); small: fits under the 7.65 cm head; else big."""
    lo, hi = aabb
    ext = hi - lo - 0.002  # AABBs carry a 1 mm margin each side
    if name.startswith("shape-cable") or name.startswith("shape-tongs"):
        return "deformable"
    if ext[2] < 0.012:
        return "flat"
    if ext[2] > 1.3 * min(ext[0], ext[1]):
        return "unstable"
    return "small" if max(ext[0], ext[1]) <= 0.0765 else "big"


CATEGORIES = ("big", "small", "flat", "unstable", "deformable")
CATEGORY_TITLES = {"big": "Big and stable", "small": "Small and stable", "flat": "Flat", "unstable": "Unstable",
                   "deformable": "Deformable"}


def collect_labels(objects: list[str], poses: int, trials: dict[str, int], hold_s: float, out: Path, workers: int,
                   log=lambda s: print(s, file=sys.stderr)) -> dict:  # noqa: ANN001
    """Label every object in `poses` random poses on `workers` processes, with progress."""
    out.mkdir(parents=True, exist_ok=True)
    jobs = [LabelJob(o, seed, trials, hold_s, out) for o in objects for seed in range(poses)]
    start = time.perf_counter()

    def describe(r: dict) -> str:
        state = "had it" if r["skipped"] else ", ".join(f"good {r['good'][n]}/{trials[n]} {n}" for n in GRIPPER_NAMES)
        again = f" (labelled again: {r['redone']})" if r.get("redone") else ""
        return f"{r['object']} pose {r['seed']}: {state}{again}"

    new = [r for r in run_pool(label_image, jobs, workers, describe, log) if not r["skipped"]]
    done, good = len(new), {n: sum(r["good"][n] for r in new) for n in GRIPPER_NAMES}
    return {"images": done, "good": good, "wall_s": time.perf_counter() - start}


@dataclass(frozen=True)
class LabelSet:
    """All labelled rectangles of a folder, as arrays (one row per rectangle)."""

    features: np.ndarray  # (N, 938)
    held: np.ndarray  # (N,) 1 held, 0 not (untried random rectangles count as not)
    tried: np.ndarray  # (N,) 1 tried in the cell
    gripper: np.ndarray  # (N,) index into GRIPPER_NAMES
    image: np.ndarray  # (N,) image index
    rects: np.ndarray  # (N, 5)
    objects: list[str]  # per image
    files: list[Path]  # per image


def label_frame(data: dict) -> object:
    """The overhead CameraFrame stored in a label file."""
    from sim_cell.interface import CameraFrame, Pose

    pose = data["pose"]
    return CameraFrame(data["rgb"], data["depth"], 0.0, Pose(tuple(pose[:3]), tuple(pose[3:])), data["intrinsics"])


def label_files(folder: Path) -> list[Path]:
    """The label files of a folder; ValueError if there are none."""
    files = sorted(folder.glob("*.npz"))
    if not files:
        raise ValueError(f"{folder}: no label files (run `gripcell collect planner` first)")
    return files


def load_labels(folder: Path) -> LabelSet:
    """Every label file in a folder, with features computed by the current code from the stored images.

    ValueError names a corrupt file."""
    files = label_files(folder)
    return label_set([read_label_image(f) for f in files], files)


def label_set(images: list[dict], files: list[Path] | None = None) -> LabelSet:
    """Label images (read_label_image) as one LabelSet, with features computed by the current code."""
    from perception.grasp import planner
    from perception.grasp.rect import GraspRect

    parts: dict[str, list] = {k: [] for k in ("features", "held", "tried", "gripper", "image", "rects")}
    for i, d in enumerate(images):
        for k in ("held", "tried", "gripper", "rects"):
            parts[k].append(d[k])
        scene = planner.prepare(label_frame(d), TABLE_RGB, anywhere=True)  # a label set's rectangles may lie anywhere
        parts["features"].append(scene.features.of([GraspRect(*r) for r in d["rects"]]))
        parts["image"].append(np.full(len(d["held"]), i))
    cat = {k: np.concatenate(v) for k, v in parts.items()}
    return LabelSet(cat["features"].astype(np.float64), cat["held"], cat["tried"], cat["gripper"], cat["image"],
                    cat["rects"], [str(d["object"]) for d in images], list(files or []))


LABEL_IMAGE_KEYS = ("rgb", "depth", "intrinsics", "pose", "rects", "held", "tried", "gripper", "object", "seed")


def read_label_image(path: Path) -> dict:
    """One label file's image, rectangles and outcomes (LABEL_IMAGE_KEYS); ValueError names a corrupt file."""
    try:
        with np.load(path, allow_pickle=False) as d:
            return {k: d[k] for k in LABEL_IMAGE_KEYS}
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as err:
        raise ValueError(f"{path}: corrupt label file ({err})") from None


def pack_images(images: list[dict], path: Path) -> None:
    """Label images (read_label_image) in one compressed file, shipped with the rankers."""
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, count=len(images), **{f"{k}_{i}": img[k] for i, img in enumerate(images)
                                                    for k in LABEL_IMAGE_KEYS})


def unpack_images(path: Path) -> list[dict]:
    """The label images of a pack_images file; ValueError names a missing or corrupt file."""
    try:
        with np.load(path, allow_pickle=False) as d:
            return [{k: d[f"{k}_{i}"] for k in LABEL_IMAGE_KEYS} for i in range(int(d["count"]))]
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as err:
        raise ValueError(f"{path}: missing or corrupt held-out label set ({err})") from None


def held_out_images(labels: Path | None) -> list[dict]:
    """The rankers' held-out label images: shipped with them (labels None), or those of a label folder.

    BadInput names a missing or corrupt set or folder."""
    from app.errors import BadInput
    from perception.grasp.weights import HELD_OUT_FILE, WEIGHTS_DIR, PlannerWeightsError, held_out_objects

    try:
        if labels is None:
            return unpack_images(WEIGHTS_DIR / HELD_OUT_FILE)
        held_out = set(held_out_objects())
        images = [read_label_image(f) for f in label_files(labels)]
    except (ValueError, PlannerWeightsError) as err:
        raise BadInput(str(err)) from None
    images = [d for d in images if str(d["object"]) in held_out]
    if not images:
        raise BadInput(f"{labels}: no label images of the rankers' held-out objects")
    return images
