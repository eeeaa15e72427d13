"""`gripcell collect lstm --grasp GRIPPER`: wrist-camera sequences of the one loop's grasps, for the `lstm` source.

Each run is the one loop (`app.run.loop.run_scenario`) on a training object, driven by the gripper's teacher (the
bed's wrist force-torque sensor, the origami's load cell), with a tap that keeps every wrist frame as the loop
received it and labels it with the load cell's force and the wrist sensor's reading at the tick the frame was taken
(labels only). The bed's network learns the wrist sensor's reading: its press target is a reading of that sensor
(the pins' push on the object and on the table around it), and a lab would train so before taking the sensor off.
The origami's learns the load cell's grip force. The bed's sequences end once it has jammed: the LSTM serves its
press, while the pins still move; after that the bed is rigid and its image tells no force. Objects: the bed's are
the planner's training shapes and random_urdfs of 000-499 (its evaluation set, 500-699, stays unseen); the
origami's are the deformable suite at seeds 100 and up (`gripcell bench fragile --suite deformable` judges seeds 0
to 2).
"""

from __future__ import annotations

import dataclasses
import json
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from app.campaign.engine import Engine
from app.lstm.collect import run_missing
from app.machine import machine
from perception.force.dataset import DatasetError, write_shard
from perception.force.lstm.dataset import GRASP_ARRAYS, GraspSequenceDataset
from sim_cell.interface import Actuator, Observation

TEACHERS = {Actuator.VACUUM: "wrist-ft", Actuator.PRESSURE: "oracle"}  # what drives a collection run, by actuator
SCENARIOS = {Actuator.VACUUM: "pick-top", Actuator.PRESSURE: "fragile"}  # ... and its scenario
SHAPES = ("L", "T", "plate", "pen", "brick", "cable", "tongs")
FIRST_SEED = 100  # the origami's runs start here: the bench's seeds (0 to 2) stay unseen
JAMMED_KEEP_S = 0.5  # the bed's sequence goes on this long after it jammed (s), then the run stops


class _Enough(Exception):
    """The tap has what it came for: stop the run (the bed has jammed)."""


@dataclasses.dataclass(frozen=True)
class GraspRunSpec:
    """One collection run: a gripper on an object at a seed."""

    gripper: str
    object: str
    seed: int

    @property
    def id(self) -> str:
        return f"{self.gripper}-{self.object.replace('/', '_').replace('.urdf', '')}-s{self.seed}"

    def meta(self) -> dict:
        return {"gripper": self.gripper, "object": self.object, "seed": self.seed}


def runs_for(gripper: str, actuator: Actuator, count: int) -> list[GraspRunSpec]:
    """The default collection of a gripper: `count` runs over its training objects."""
    if actuator is Actuator.VACUUM:
        from app.planner.data import TRAIN_URDFS

        objects = [f"shape-{s}-{i}" for i in range(3) for s in SHAPES]
        ids = np.linspace(TRAIN_URDFS.start, TRAIN_URDFS.stop - 1, max(count - len(objects), 1)).round().astype(int)
        objects += [f"random_urdfs/{i:03d}/{i:03d}.urdf" for i in ids]
        return [GraspRunSpec(gripper, o, k) for k, o in enumerate(objects[:count])]
    from sim_cell.objects import DEFORMABLE_SUITE

    return [GraspRunSpec(gripper, DEFORMABLE_SUITE[k % len(DEFORMABLE_SUITE)], FIRST_SEED + k) for k in range(count)]


def _scenario(spec: GraspRunSpec, actuator: Actuator):  # noqa: ANN202 - app.run.scenario.Scenario
    from app.run.pick_bench import dropped_pose
    from app.run.scenario import load_scenario, scenario_path

    base = load_scenario(scenario_path(SCENARIOS[actuator]))
    base = dataclasses.replace(base, force_source=TEACHERS[actuator])
    if actuator is Actuator.VACUUM:
        return dropped_pose(base, spec.object, spec.seed, spec.gripper)
    rng = np.random.default_rng(spec.seed)  # a spread of held forces up to the limit's neighbourhood (the bench holds
    # half of each limit and raises it towards 0.9 on a slip): the data must show where the dent stops telling
    grasp = dataclasses.replace(base.grasp, target_fraction_of_limit=float(rng.uniform(0.25, 0.85)))
    cell = dataclasses.replace(base.cell, object=spec.object, seed=spec.seed, gripper=spec.gripper)
    return dataclasses.replace(base, cell=cell, grasp=grasp)


class _Tap:
    """Keeps each fresh wrist frame, and each tick's load cell and command, for labelling after the run."""

    def __init__(self, until_jammed: bool) -> None:
        self.until_jammed = until_jammed
        self.frames: list[tuple[float, np.ndarray]] = []
        self.ticks: dict[float, tuple[float, float, float]] = {}  # stamp -> (load cell (N), wrist sensor (N), command)
        self._jammed_at: float | None = None

    def __call__(self, obs: Observation, command: float) -> None:
        wrist = obs.head.wrist_force_n if obs.head is not None else 0.0
        self.ticks[round(obs.stamp_s, 6)] = (obs.load_cell_force_n, wrist, command)  # truth: a label
        if obs.wrist is not None and (not self.frames or obs.wrist.stamp_s > self.frames[-1][0]):
            self.frames.append((obs.wrist.stamp_s, obs.wrist.rgb))
        if self.until_jammed and command > 0.0:
            self._jammed_at = obs.stamp_s if self._jammed_at is None else self._jammed_at
            if obs.stamp_s - self._jammed_at >= JAMMED_KEEP_S:
                raise _Enough

    def arrays(self, break_force_n: float | None = None) -> dict[str, np.ndarray]:
        """The labelled frames; with a break force, only those before the object broke (a broken one shows crushed red,
        which no estimate may learn the force from)."""
        kept = [(t, rgb, self.ticks[round(t, 6)]) for t, rgb in self.frames if round(t, 6) in self.ticks]
        if break_force_n is not None:
            over = [k for k, (_, _, tick) in enumerate(kept) if tick[0] > break_force_n]
            kept = kept[:over[0]] if over else kept
        if not kept:
            raise RuntimeError("the run gave no wrist frame")
        return {"rgb": np.stack([k[1] for k in kept]), "force_n": np.array([k[2][0] for k in kept], np.float32),
                "wrist_force_n": np.array([k[2][1] for k in kept], np.float32),
                "stamp_s": np.array([k[0] for k in kept], np.float32),
                "command": np.array([k[2][2] for k in kept], np.float32)}


def run_one(spec: GraspRunSpec) -> dict[str, np.ndarray]:
    """One run's arrays (`GRASP_ARRAYS`)."""
    from app.run.loop import run_scenario
    from sim_cell.grippers import make_gripper
    from sim_cell.objects import resolve_object

    actuator = make_gripper(spec.gripper).spec.actuator
    tap = _Tap(until_jammed=actuator is Actuator.VACUUM)
    try:
        run_scenario(_scenario(spec, actuator), "", None, tap=tap)
    except _Enough:
        pass
    return tap.arrays(resolve_object(spec.object).break_force_n)


def _work(args: tuple[GraspRunSpec, str]) -> tuple[GraspRunSpec, str, int, str, float]:
    spec, root = args
    start = time.perf_counter()
    rel, n, digest = write_shard(Path(root), spec.id, run_one(spec), GRASP_ARRAYS)
    return spec, rel, n, digest, time.perf_counter() - start


def collect_grasps(out: Path, gripper: str, runs: int, workers: int, engine: Engine | None = None,
                   log: Callable[[str], None] = lambda s: print(s, file=sys.stderr)) -> dict:
    """Collect a gripper's grasp sequences into `out`, keeping the intact runs already there. DatasetError if `out`
    holds another gripper's (one data set, one camera)."""
    from sim_cell.grippers import make_gripper

    spec = make_gripper(gripper).spec
    if spec.actuator not in TEACHERS:
        raise DatasetError(f"--grasp {gripper}: the lstm source serves {', '.join(a.value for a in TEACHERS)} "
                           f"grippers, not {spec.actuator.value}")
    dataset = GraspSequenceDataset(out, create=True, frame_hz=30.0)
    others = {e.meta.get("gripper") for e in dataset.episodes} - {gripper}
    if others:
        raise DatasetError(f"{out}: it holds {', '.join(sorted(map(str, others)))}'s runs; collect {gripper}'s into "
                           "another --out")
    wanted = runs_for(gripper, spec.actuator, runs)
    tally = run_missing(dataset, wanted, _work, out, workers, engine, log, f"{gripper} runs")
    report = {"runs": len(dataset.episodes), "new_runs": tally["done"], "failed_runs": tally["failed"],
              "new_frames": tally["frames"], "wall_s": tally["wall_s"], "workers": workers, "gripper": gripper,
              "out": str(out), "machine": machine()}
    if tally["ran"]:
        (out / "collection.json").write_text(json.dumps(report, indent=1))
    return report


# ----- training the shipped network ---------------------------------------------------------------
def sequences(dataset: GraspSequenceDataset, bed: bool) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """Each run's (id, prepared frames (N, inputs), force (N,) N), in run order; a bed's (`bed`) cut where it jammed
    (its press is what the source estimates)."""
    from perception.force.lstm.config import PRESETS
    from perception.force.lstm.preprocess import prepare_sequence

    out = []
    for ep in dataset.episodes:
        a = dataset.load(ep)
        fluid = np.flatnonzero(a["command"] > 0.0)
        end = int(fluid[0]) if len(fluid) and bed else len(a["force_n"])
        label = a["wrist_force_n"] if bed else a["force_n"]  # what the source stands in for
        out.append((ep.id, prepare_sequence(a["rgb"][:end], PRESETS[SHIPPED_PRESET].preprocess),
                    label[:end].astype(np.float64)))
    return out


NOISE_EDGES_N = (0.0, 0.25, 0.5, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 8.0, 12.0, 16.0, 20.0, 25.0, 30.0)  # bins of the
# estimate for its held-out error
NOISE_MIN_WINDOWS = 30  # a bin with fewer held-out windows takes its neighbour's error


def noise_model(net, val: list[tuple[str, np.ndarray, np.ndarray]], steps: int) -> tuple[list[float], list[float]]:  # noqa: ANN001
    """The network's held-out RMS error per bin of its own estimate (N), never falling as the estimate rises: the
    source's sigma at a reading (a network that reads low where its image saturates must not be surer there)."""
    from perception.force.lstm.train import windows

    pairs = [windows(f, y, steps) for _, f, y in val]  # views: each run's windows predicted in batches, not copied whole
    pred = np.concatenate([net.force_n(x) for x, _ in pairs])
    y = np.concatenate([p[1] for p in pairs])
    sigma, last = [], float(np.sqrt(np.mean((pred - y) ** 2)))
    for k, lo in enumerate(NOISE_EDGES_N):
        hi = NOISE_EDGES_N[k + 1] if k + 1 < len(NOISE_EDGES_N) else np.inf
        inside = (pred >= lo) & (pred < hi)
        if inside.sum() >= NOISE_MIN_WINDOWS:
            last = float(np.sqrt(np.mean((pred[inside] - y[inside]) ** 2)))
        sigma.append(max(last, sigma[-1] if sigma else 0.0))
    return list(NOISE_EDGES_N), sigma


SHIPPED_PRESET = "wrist"  # the loop's: last-step (the seed's mean over steps trails a press by half its window, 1.3 s
# here) on the whole wrist frame


def train_shipped(data: Path, epochs: int, seed: int, out: Path | None,
                  log: Callable[[str], None] = lambda s: print(s, file=sys.stderr)) -> dict:
    """Train the `lstm` source's network of the gripper whose runs `data` holds (one run in seven validates) and
    write it as the shipped weight file (or into `out`); returns its metrics."""
    from perception.force.lstm.config import PRESETS
    from perception.force.lstm.model import save_weights
    from perception.force.lstm.runtime import shipped_path
    from perception.force.lstm.train import TrainConfig, train
    from sim_cell.grippers import make_gripper

    dataset = GraspSequenceDataset(data)
    grippers = {e.meta["gripper"] for e in dataset.episodes}
    if len(grippers) != 1 or len(dataset.episodes) < 2:
        raise DatasetError(f"{data}: {len(dataset.episodes)} runs of {len(grippers)} grippers; training needs two or "
                           "more runs of one")
    gripper = grippers.pop()
    seqs = sequences(dataset, make_gripper(gripper).spec.actuator is Actuator.VACUUM)
    val = seqs[3::7] or seqs[-1:]  # one run in seven; the last of a few
    tr = [s for s in seqs if s not in val]
    scale = float(max(1.0, np.ceil(np.percentile(np.concatenate([s[2] for s in tr]), 95))))  # outputs near 1
    model = dataclasses.replace(PRESETS[SHIPPED_PRESET], force_scale_n=scale)
    cfg = TrainConfig(model=model, epochs=epochs, seed=seed)
    net, hist = train([s[1:] for s in tr], [s[1:] for s in val], cfg, log)
    edges, sigma = noise_model(net, val, model.steps)
    path = (out / f"lstm_{gripper}.npz") if out is not None else shipped_path(gripper)  # its folder made as written
    metrics = {"val_mse": hist.best_val_mse, "best_epoch": hist.best_epoch, "train_runs": len(tr),
               "val_runs": len(val), "val_ids": [s[0] for s in val], "gripper": gripper, "preset": SHIPPED_PRESET,
               "noise_edges_n": edges, "noise_sigma_n": sigma,
               "command": f"gripcell train lstm --data {data} --epochs {epochs} --seed {seed}" + (
                   f" --out {out}" if out is not None else " --ship"), "machine": machine()}
    save_weights(path, net, metrics=metrics)
    return metrics | {"weights": str(path)}
