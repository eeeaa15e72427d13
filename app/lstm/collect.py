"""Poke data by seed 002's protocol (sec. 4.1 and 4.3): sets of four touches, 14 sets per material, and for the tube
also 14 sets with the light changed and 14 with the rod posed 5 degrees."""

from __future__ import annotations

import hashlib
import json
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from app.campaign.engine import Done, Engine, LocalEngine
from app.machine import machine
from perception.force.dataset import DatasetError, ForceDataset, write_shard
from perception.force.lstm.dataset import POKE_ARRAYS, PokeDataset
from sim_cell.deformable import MATERIALS
from sim_cell.poke import DEFAULT_POKE, PokeConfig, PokeStation, Variation, random_touches

SETS_PER_MATERIAL = 14  # the seed's (its Tables 1 and 7)
VARIED_MATERIAL = "tube"  # the material of the light and pose sets (the seed's section 4.3)
PLACEMENT_M = 0.0  # how far from the material's centre a set may poke (m): the seed's station pokes one spot (its
# stage moves along z alone, the object stays put); > 0 re-seats the material before each set, a harder protocol


@dataclass(frozen=True)
class SetSpec:
    """One set of the protocol."""

    id: str
    material: str
    variation: str  # a `Variation` value
    index: int  # 0 to 13 within its material and variation
    seed: int
    placement_m: float = PLACEMENT_M  # the set pokes within this of the material's centre, in x and y (m)

    def meta(self) -> dict:
        return asdict(self)


def protocol(sets: int = SETS_PER_MATERIAL, materials: tuple[str, ...] = tuple(MATERIALS), seed: int = 0,
             placement_m: float = PLACEMENT_M) -> list[SetSpec]:
    """Every set: each material's normal sets, then the varied material's light and pose sets."""
    out = []
    for name in materials:
        variations = [Variation.NORMAL] + ([Variation.LIGHT, Variation.POSE] if name == VARIED_MATERIAL else [])
        for v in variations:
            for k in range(sets):
                sid = f"{name}_{v.value}_{k:02d}"
                digest = int(hashlib.sha256(f"{sid}/{seed}".encode()).hexdigest()[:8], 16)
                out.append(SetSpec(sid, name, v.value, k, digest, placement_m))
    return out


def run_set(spec: SetSpec, config: PokeConfig = DEFAULT_POKE) -> dict[str, np.ndarray]:
    """One set's arrays (`POKE_ARRAYS`)."""
    rng = np.random.default_rng(spec.seed)
    material = MATERIALS[spec.material]
    offset = tuple(rng.uniform(-spec.placement_m, spec.placement_m, 2))
    with PokeStation(material, Variation(spec.variation), config, offset_xy_m=offset) as station:
        record = station.run(random_touches(material, rng))
    return {k: getattr(record, k) for k in POKE_ARRAYS}


def _work(args: tuple[SetSpec, str]) -> tuple[SetSpec, str, int, str, float]:
    spec, root = args
    start = time.perf_counter()
    rel, n, digest = write_shard(Path(root), spec.id, run_set(spec), POKE_ARRAYS)
    return spec, rel, n, digest, time.perf_counter() - start


def collect(out: Path, workers: int, sets: int = SETS_PER_MATERIAL, materials: tuple[str, ...] = tuple(MATERIALS),
            seed: int = 0, log: Callable[[str], None] = lambda s: print(s, file=sys.stderr),
            engine: Engine | None = None, placement_m: float = PLACEMENT_M) -> dict:
    """Collect the protocol's sets into `out`, keeping the intact ones already there (a damaged one is run again).

    DatasetError if `out` holds sets of another placement (one data set, one protocol)."""
    config = DEFAULT_POKE
    dataset = PokeDataset(out, create=True, image_shape=(config.camera.height, config.camera.width, 3),
                          frame_hz=config.camera.rate_hz)
    others = {e.meta.get("placement_m") for e in dataset.episodes} - {placement_m}
    if others:
        raise DatasetError(f"{out}: its sets were collected with --placement-mm "
                           f"{', '.join('unrecorded' if o is None else f'{1e3 * o:g}' for o in others)}, not "
                           f"{1e3 * placement_m:g}; collect into another --out")
    wanted = protocol(sets, materials, seed, placement_m)
    tally = run_missing(dataset, wanted, _work, out, workers, engine, log, "poke sets")
    report = {"sets": len(dataset.episodes), "new_sets": tally["done"], "failed_sets": tally["failed"],
              "new_frames": tally["frames"], "wall_s": tally["wall_s"], "workers": workers, "out": str(out),
              "machine": machine()}
    if tally["ran"]:
        (out / "collection.json").write_text(json.dumps(report, indent=1))
    return report


def run_missing(dataset: ForceDataset, wanted: list, work: Callable, out: Path, workers: int, engine: Engine | None,
                log: Callable[[str], None], what: str) -> dict:
    """Run the wanted episodes (each with an `id` and a `meta()`) that the data set lacks or holds damaged, on the
    engine, adding each shard to the manifest as it ends (a failed one is not: the next resume runs it). `work` maps
    (spec, root) to (spec, shard file, frames, SHA-256, seconds). The tally: done, failed, frames, ran, wall_s."""
    missing = set(dataset.missing([s.id for s in wanted], log))
    todo = [s for s in wanted if s.id in missing]
    log(f"collect: {len(wanted) - len(todo)} of {len(wanted)} {what} already in {out}; {len(todo)} to run on "
        f"{workers} workers")
    tally = {"done": 0, "failed": 0, "frames": 0, "ran": len(todo)}
    start = time.perf_counter()

    def on_done(d: Done) -> None:
        if d.error is not None:
            tally["failed"] += 1
            log(f"[{tally['done'] + tally['failed']}/{len(todo)}] {todo[d.index].id} FAILED: {d.error}")
            return
        spec, rel, n, digest, seconds = d.result
        dataset.add(spec.id, rel, n, digest, spec.meta())
        tally["done"] += 1
        tally["frames"] += n
        log(f"[{tally['done'] + tally['failed']}/{len(todo)}] {spec.id}: {n} frames in {seconds:.1f} s")

    if todo:
        (engine or LocalEngine(workers)).run(work, [(s, str(out)) for s in todo], on_done)
    return tally | {"wall_s": time.perf_counter() - start}
