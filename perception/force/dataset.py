"""The on-disk force data set: one compressed shard per episode and a manifest.

Format `gripcell-force`, version 1 (see docs/force_data.md):

    DIR/manifest.json        format, version, image size, frame rate, and one entry per finished
                             episode: its shard file, frame count, SHA-256 and metadata
    DIR/episodes/<id>.npz    rgb (N, H, W, 3) uint8 wrist images; pressure_pa (N,) float32 measured
                             pressure; keypoints_px (N, K, 2) float32 true marker pixels (u, v);
                             force_n (N,) float32 true load-cell force; contact (N,) bool;
                             command_pa (N,) float32; stamp_s (N,) float32

A shard is written to a temporary name and renamed into place, and the manifest is rewritten the
same way after it, so an interrupted collection leaves only finished episodes behind.
"""

from __future__ import annotations

import hashlib
import json
import os
import zipfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

FORMAT = "gripcell-force"
VERSION = 1
ARRAYS = ("rgb", "pressure_pa", "keypoints_px", "force_n", "contact", "command_pa", "stamp_s")
CONTACT_FORCE_N = 0.1  # a frame is "in contact" above this true grip force (N): the estimators' threshold


def split_of(episode_id: str) -> str:
    """train, val or test, fixed by the episode id (70, 10 and 20 % of the episodes)."""
    h = int(hashlib.sha256(episode_id.encode()).hexdigest()[:8], 16) % 100
    return "train" if h < 70 else "val" if h < 80 else "test"


class DatasetError(Exception):
    """A missing, corrupt or mismatched data set or shard (one-line message)."""


@dataclass(frozen=True)
class Episode:
    """One manifest entry: a finished episode and what it holds."""

    id: str
    file: str  # shard path relative to the data set root
    frames: int
    sha256: str
    meta: dict  # gripper, object, category, end, length_mm, background, profile, seed, world ("clean", or "real":
    # `collect force --world real`)


def sha256_file(path: Path) -> str:
    """Hex SHA-256 of a file, read in 1 MiB blocks."""
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _atomic_write(path: Path, write: Callable[[Path], None]) -> None:
    tmp = path.with_name(path.name + ".tmp")
    write(tmp)
    os.replace(tmp, path)


def write_bytes_atomic(path: Path, data: bytes) -> str:
    """Write a file whole or not at all (aside, then renamed; its folder made); returns the data's SHA-256."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    _atomic_write(path, lambda tmp: tmp.write_bytes(data))
    return hashlib.sha256(data).hexdigest()


def write_shard(root: Path, episode_id: str, arrays: dict[str, np.ndarray],
                names: tuple[str, ...] = ARRAYS) -> tuple[str, int, str]:
    """Write one episode's arrays (those named) atomically; returns (relative file, frames, sha256)."""
    missing = [k for k in names if k not in arrays]
    if missing:
        raise ValueError(f"episode {episode_id} lacks {', '.join(missing)}")
    rel = f"episodes/{episode_id}.npz"
    path = root / rel
    path.parent.mkdir(parents=True, exist_ok=True)

    def write(tmp: Path) -> None:
        with open(tmp, "wb") as f:
            np.savez_compressed(f, **{k: arrays[k] for k in names})

    _atomic_write(path, write)
    return rel, int(len(arrays["force_n"])), sha256_file(path)


class ForceDataset:
    """A force data set on disk: its manifest, and shards loaded (and checked) on demand. Another data set of the same
    layout (the LSTM's poke sets) is a subclass naming its own format, arrays and the command that collects it."""

    FORMAT = FORMAT
    ARRAYS = ARRAYS
    COLLECT = "gripcell collect force"

    def __init__(self, root: Path, create: bool = False, image_shape: tuple[int, int, int] = (128, 128, 3),
                 frame_hz: float = 15.0) -> None:
        self.root = Path(root)
        self.manifest_path = self.root / "manifest.json"
        if not self.manifest_path.exists():
            if not create:
                raise DatasetError(f"{self.root}: no manifest.json (not a {self.FORMAT} data set; run `{self.COLLECT}`)")
            self.root.mkdir(parents=True, exist_ok=True)
            self.manifest = {"format": self.FORMAT, "version": VERSION, "image": list(image_shape), "frame_hz": frame_hz,
                             "episodes": {}}
            self._save()
        self.manifest = self._read_manifest()

    def _read_manifest(self) -> dict:
        try:
            manifest = json.loads(self.manifest_path.read_text())
        except (OSError, json.JSONDecodeError) as err:
            raise DatasetError(f"{self.manifest_path}: unreadable manifest ({err})") from None
        if not isinstance(manifest, dict) or manifest.get("format") != self.FORMAT:
            raise DatasetError(f"{self.manifest_path}: not a {self.FORMAT} manifest")
        if manifest.get("version") != VERSION:
            raise DatasetError(f"{self.manifest_path}: format version {manifest.get('version')}, this build reads {VERSION}")
        return manifest

    def _save(self) -> None:
        _atomic_write(self.manifest_path, lambda tmp: tmp.write_text(json.dumps(self.manifest, indent=1)))

    @property
    def frame_hz(self) -> float:
        return float(self.manifest["frame_hz"])

    @property
    def episodes(self) -> list[Episode]:
        # a data set collected before the real world's episodes records no world: its episodes are the clean cell's
        return [Episode(k, **{**v, "meta": {"world": "clean", **v["meta"]}})
                for k, v in sorted(self.manifest["episodes"].items())]

    def has(self, episode_id: str) -> bool:
        entry = self.manifest["episodes"].get(episode_id)
        return entry is not None and (self.root / entry["file"]).exists()

    def damage(self, episode_id: str) -> str | None:
        """What is wrong with a listed episode's shard (missing, or its checksum differs from the manifest's);
        None when it is intact. Resume asks this of every kept shard, so that a corrupt one is collected again."""
        entry = self.manifest["episodes"].get(episode_id)
        if entry is None:
            return None
        path = self.root / entry["file"]
        if not path.is_file():
            return f"{path}: shard missing (listed in the manifest)"
        if sha256_file(path) != entry["sha256"]:
            return f"{path}: corrupt shard (checksum differs from the manifest)"
        return None

    def missing(self, wanted: list[str], log: Callable[[str], None]) -> list[str]:
        """Of the episodes wanted, those a collection still has to run: not listed, or listed with a damaged shard
        (forgotten here, and named to `log`); shards cut off mid-write by an interrupted run are removed."""
        for stray in (self.root / "episodes").glob("*.tmp") if (self.root / "episodes").exists() else []:
            stray.unlink()
        for episode_id in wanted:
            problem = self.damage(episode_id)
            if problem is not None:
                log(f"collect: {problem}: collecting {episode_id} again")
                self.forget(episode_id)
        return [e for e in wanted if not self.has(e)]

    def forget(self, episode_id: str) -> None:
        """Drop an episode from the manifest (rewritten atomically) and remove its shard: it will be collected again."""
        entry = self.manifest["episodes"].pop(episode_id, None)
        if entry is not None:
            (self.root / entry["file"]).unlink(missing_ok=True)
            self._save()

    def add(self, episode_id: str, file: str, frames: int, sha256: str, meta: dict) -> None:
        """Record a finished shard in the manifest (rewritten atomically)."""
        self.manifest["episodes"][episode_id] = {"file": file, "frames": frames, "sha256": sha256, "meta": meta}
        self._save()

    def select(self, **where: object) -> list[Episode]:
        """Episodes whose metadata matches every key; a value may be a tuple of allowed values."""
        def ok(ep: Episode) -> bool:
            return all(ep.meta.get(k) in (v if isinstance(v, tuple) else (v,)) for k, v in where.items())

        return [ep for ep in self.episodes if ok(ep)]

    def load(self, episode: Episode, verify: bool = True) -> dict[str, np.ndarray]:
        """All arrays of one shard; DatasetError if it is missing, corrupt or not what the manifest says."""
        path = self.root / episode.file
        if not path.exists():
            raise DatasetError(f"{path}: shard missing (listed in the manifest)")
        if verify and sha256_file(path) != episode.sha256:
            raise DatasetError(f"{path}: corrupt shard (checksum differs from the manifest)")
        try:
            with np.load(path) as data:
                arrays = {k: data[k] for k in self.ARRAYS}
        except (OSError, KeyError, ValueError, zipfile.BadZipFile, EOFError) as err:
            raise DatasetError(f"{path}: corrupt shard ({type(err).__name__}: {err})") from None
        if len(arrays["force_n"]) != episode.frames or any(len(a) != episode.frames for a in arrays.values()):
            raise DatasetError(f"{path}: corrupt shard (frame counts differ from the manifest's {episode.frames})")
        return arrays
