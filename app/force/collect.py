"""Force-data collection in the cell, by seed 000's protocol (sec. II-D).

Both gripper designs; the test object with Flat and Round ends in six lengths, and the unseen
cylinder, sphere and cup; three backgrounds; and five pressure profiles: a long hold at a constant
pressure, a slow continuous change, step-wise change, rapid grip and release, and a carry in which
the arm lifts the gripped object and moves it up, back and forth and side to side.
"""

from __future__ import annotations

import dataclasses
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
from controllers.grasp import top_down
from controllers.motion import JointMove, MotionLimits, Setpoint
from perception.force.dataset import CONTACT_FORCE_N, ForceDataset, write_shard
from perception.force.keypoints import project
from perception.grasp.choice import SIDE_GRASP_ABOVE_CENTRE
from sim_cell.interface import ArmSetpoint, Command, Pose
from sim_cell.objects import FRAGILE_SUITE, OBJECTS, resolve_object
from sim_cell.world import BACKGROUNDS, CellConfig, SimCell

GRIPPERS = ("origami3", "origami2")
PROFILES = ("hold", "slow", "steps", "rapid", "carry")
FRAGILE_PROFILES = PROFILES + ("gentle",)  # gentle: low grip forces held on the load cell, where fragile grips live
TEST_OBJECTS = tuple(name for name, o in OBJECTS.items() if o.category == "test")
UNSEEN_OBJECTS = tuple(name for name, o in OBJECTS.items() if o.category == "unseen")
FRAME_HZ = 15.0  # wrist frames stored per second of sim time
CARRY_LIMITS = MotionLimits(velocity_rad_s=0.6, acceleration_rad_s2=1.5, jerk_rad_s3=8.0)


@dataclass(frozen=True)
class EpisodeSpec:
    """One episode of the protocol."""

    id: str
    gripper: str
    object: str
    background: str
    profile: str
    seed: int
    world: str = "clean"  # "real": the wrist camera's noise and exposure and a grained table (`CellConfig.in_the_real_world`)

    @classmethod
    def of(cls, meta: dict, world: str = "clean") -> EpisodeSpec:
        """The spec a collected episode's meta was written from (`meta`), in a world of choice: the same grip."""
        return cls(meta["id"], meta["gripper"], meta["object"], meta["background"], meta["profile"], int(meta["seed"]),
                   world)

    def meta(self) -> dict:
        obj = resolve_object(self.object)
        parts = self.object.split("-")
        return {**asdict(self), "category": obj.category,
                "end": parts[1] if obj.category == "test" else None,
                "length_mm": int(parts[2]) if obj.category == "test" else None}


REPEATS = 2  # episodes per combination of the factors, each with its own seed
SHAPE_URDFS = 40  # random_urdfs (of 000 to 499, the planner's training draw) in the `shapes` suite


def _shape_objects() -> tuple[str, ...]:
    """The cell's training shapes and random_urdfs of 000 to 499, drawn as the planner draws its training objects:
    many shapes and heights in the fingers, none of the test, unseen or fragile objects."""
    from app.planner.data import training_objects

    return tuple(training_objects(SHAPE_URDFS))


SUITES = {  # which grippers and objects each collection protocol covers
    "seed000": (GRIPPERS, lambda: TEST_OBJECTS + UNSEEN_OBJECTS),  # the OriGripNet paper's protocol
    "fragile": (("origami3",), lambda: FRAGILE_SUITE),  # the fragile suite, for the force-limited scenarios
    "shapes": (GRIPPERS, _shape_objects),  # many shapes, for keypoints and low forces that carry over (both designs:
    # the joint networks of each learn the markers behind objects of many heights)
}
SUITE_PROFILES = {"seed000": PROFILES, "fragile": FRAGILE_PROFILES, "shapes": ("slow", "steps", "carry", "gentle")}
ONE_BACKGROUND = {"shapes"}  # suites that take each object and profile once, on one background in turn (seeded)
PROFILE_REPEATS = {"gentle": 4}  # profiles with more seeds than REPEATS: the low forces fragile grips live at
FRAGILE_PRESSURE_FRAC = 0.75  # fragile episodes keep their profiles under this fraction of P_max: low forces


def protocol(seed: int = 0, suite: str = "seed000", world: str = "clean") -> list[EpisodeSpec]:
    """Every episode of a suite's protocol, in a seeded order so that any prefix spans the factors; world: the clean
    cell's, or the real world's (their own episodes and seeds, beside the clean ones in one data set)."""
    specs = []
    grippers, objects = SUITES[suite]
    for g in grippers:
        for i, o in enumerate(objects()):
            if suite in ONE_BACKGROUND:
                combos = [(list(BACKGROUNDS)[(i + j + seed) % len(BACKGROUNDS)], p, 0) for j, p in enumerate(SUITE_PROFILES[suite])]
            else:
                combos = [(b, p, r) for b in BACKGROUNDS for p in SUITE_PROFILES[suite]
                          for r in range(PROFILE_REPEATS.get(p, REPEATS))]
            for b, p, r in combos:
                key = f"{g}_{o.split('/')[1] if o.startswith('random_urdfs/') else o}_{b}_{p}_{r}"
                key += "_real" * (world == "real")
                s = int(hashlib.sha256(f"{seed}:{key}".encode()).hexdigest()[:8], 16)
                specs.append(EpisodeSpec(key, g, o, b, p, s, world))
    order = np.random.default_rng(seed).permutation(len(specs))
    return [specs[i] for i in order]


# ----- pressure profiles: t (s) -> command (Pa), each with its length (s) ---------------------------
def _profile(name: str, p_max: float, rng: np.random.Generator) -> tuple[Callable[[float], float], float]:
    if name == "hold":
        level, hold = rng.uniform(0.5, 1.0) * p_max, rng.uniform(3.5, 5.0)
        return (lambda t: level if 0.3 < t < 0.3 + hold else 0.0), hold + 1.3
    if name == "slow":
        peak, rise = rng.uniform(0.7, 1.0) * p_max, rng.uniform(2.5, 3.5)
        return (lambda t: peak * max(0.0, 1.0 - abs(t - rise) / rise)), 2 * rise + 0.5
    if name == "steps":
        levels = np.sort(rng.uniform(0.3, 1.0, 4)) * p_max
        levels = np.concatenate([levels, levels[-2::-1], [0.0]])
        dwell = rng.uniform(0.6, 0.9)
        return (lambda t: float(levels[min(int(t / dwell), len(levels) - 1)])), dwell * len(levels) + 0.5
    if name == "rapid":
        cycles, period = int(rng.integers(2, 4)), rng.uniform(1.4, 1.8)
        peaks = rng.uniform(0.6, 1.0, cycles) * p_max
        return (lambda t: float(peaks[min(int(t / period), cycles - 1)]) if (t % period) < 0.5 * period
                and t < cycles * period else 0.0), cycles * period + 0.5
    if name == "carry":
        level = rng.uniform(0.8, 1.0) * p_max
        return (lambda t: level if t < 5.6 else 0.0), 6.6
    raise KeyError(f"unknown profile {name!r} (known: {', '.join(PROFILES)})")


class GentleGrip:
    """The `gentle` profile: close slowly, then hold three low grip forces on the load cell (labels may read it),
    with a lift during the second, and release. Fragile grips live at these forces."""

    dwell_s = 1.4
    length_s = 9.0

    def __init__(self, break_force_n: float, p_max: float, rng: np.random.Generator) -> None:
        self.levels = np.minimum(rng.uniform(0.15, 1.0, 3) * break_force_n, 3.0)
        self.p_max = p_max
        self.command = 0.0
        self.touched_at: float | None = None

    def update(self, t: float, force_n: float, dt: float) -> float:
        if self.touched_at is None:
            self.command += 20e3 * dt
            if force_n > 0.03 or self.command >= self.p_max:
                self.touched_at = t
        else:
            k = int((t - self.touched_at) / self.dwell_s)
            if k >= len(self.levels):
                self.command = 0.0
            else:
                self.command += float(np.clip(15e3 * (self.levels[k] - force_n) * dt, -15e3 * dt, 15e3 * dt))
        self.command = float(np.clip(self.command, 0.0, self.p_max))
        return self.command

    def moves(self, t: float) -> float | None:
        """The lift's height (m) from the grasp pose while the second level holds, else None."""
        if self.touched_at is None:
            return None
        k = (t - self.touched_at) / self.dwell_s
        return 0.05 if 1.2 <= k < 1.8 else (0.0 if k >= 1.8 else None)


def _carry_offsets(rng: np.random.Generator) -> list[tuple[float, np.ndarray]]:
    """(start time (s), TCP offset from the grasp pose (m)) of each arm move in a carry episode."""
    up, dx, dy = rng.uniform(0.04, 0.08), rng.uniform(0.02, 0.04), rng.uniform(0.02, 0.04)
    path = [(1.2, (0, 0, up)), (2.0, (dx, 0, up)), (2.6, (-dx, 0, up)), (3.2, (0, dy, up)),
            (3.8, (0, -dy, up)), (4.4, (0, 0, up)), (4.9, (0, 0, 0.015))]
    return [(t, np.array(v, float)) for t, v in path]


class _Arm:
    """Jerk-limited moves of the arm between TCP poses, one Ruckig move at a time."""

    def __init__(self, cell: SimCell, q: np.ndarray) -> None:
        self.cell = cell
        self.setpoint = Setpoint(q.copy(), np.zeros(cell.arm_dof), np.zeros(cell.arm_dof))
        self.move: JointMove | None = None

    def go(self, pose: Pose, limits: MotionLimits) -> None:
        q = self.cell.inverse_kinematics(pose, self.setpoint.q)
        self.move = JointMove(self.setpoint, q, limits, self.cell.control_dt_s)

    def tick(self) -> ArmSetpoint | None:
        if self.move is None:
            return None
        self.setpoint = self.move.update()
        return ArmSetpoint(self.setpoint.q, self.setpoint.qd)

    @property
    def done(self) -> bool:
        return self.move is None or self.move.finished


def _squeezed_along_x(config: CellConfig) -> SimCell:
    """The cell, with the object turned so that its squeeze axis lies near the world's x: the side grasp's wrist
    reaches only yaws near 0 and pi/2 from home (an object whose own axis lies at 1.0 to 1.4 rad is out of reach).
    Built again only when the object needs the turn."""
    cell = SimCell(config)
    turn = (cell.object.grip_yaw_rad + np.pi / 2) % np.pi - np.pi / 2  # the same squeeze axis, within +-pi/2 of x
    if abs(turn) < 0.3:
        return cell
    cell.close()
    return SimCell(dataclasses.replace(config, object_yaw_rad=config.object_yaw_rad - turn))


def run_episode(spec: EpisodeSpec) -> dict[str, np.ndarray]:
    """Drive one episode in a fresh cell and return its frames (see perception/force/dataset.py)."""
    rng = np.random.default_rng(spec.seed)
    fragile = resolve_object(spec.object).category == "fragile"
    config = CellConfig(gripper=spec.gripper, object=spec.object, background=spec.background, seed=spec.seed,
                        object_yaw_rad=float(rng.uniform(-0.15, 0.15)),
                        break_force_n=float("inf") if fragile else None)  # labels need it whole
    if spec.world == "real":
        config = config.in_the_real_world()
    with _squeezed_along_x(config) as cell:
        obs = cell.observe(wrist=False, overhead=False)
        arm = _Arm(cell, obs.arm_q)
        centre = np.array(cell.object.start_pose.position)
        # Fragile episodes are gripped where the grasp controller grips them.
        above = SIDE_GRASP_ABOVE_CENTRE * cell.object.half_extents_m[2] if fragile else 0.0
        if 2.0 * cell.object.half_extents_m[0] > cell.gripper.opening_m - 0.01:  # too wide for the open fingers:
            above = cell.object.half_extents_m[2] + 0.04  # they close in the air above it (frames without contact)
        grasp = top_down(np.array([centre[0], centre[1], max(centre[2] + above, 0.02)]), cell.object.grip_yaw_rad)
        for pose in (Pose(tuple(centre + [0, 0, 0.12]), grasp.orientation), grasp):  # not recorded
            arm.go(pose, MotionLimits())
            while not arm.done:
                cell.act(Command(arm.tick(), 0.0))
                cell.step()
        for _ in range(int(0.3 / cell.control_dt_s)):
            cell.act(Command(arm.tick(), 0.0))
            cell.step()
        return _record(cell, arm, spec, grasp, rng, FRAGILE_PRESSURE_FRAC if fragile else 1.0)


def _record(cell: SimCell, arm: _Arm, spec: EpisodeSpec, grasp: Pose, rng: np.random.Generator,
            pressure_frac: float) -> dict[str, np.ndarray]:
    gentle = None
    if spec.profile == "gentle":
        gentle = GentleGrip(resolve_object(spec.object).break_force_n or 5.0, pressure_frac * cell.gripper.pressure_max_pa, rng)
        schedule, length_s = (lambda t: 0.0), gentle.length_s
    else:
        schedule, length_s = _profile(spec.profile, pressure_frac * cell.gripper.pressure_max_pa, rng)
    lifted: float | None = None
    moves = _carry_offsets(rng) if spec.profile == "carry" else []
    every = max(1, round(1.0 / (FRAME_HZ * cell.control_dt_s)))
    frames: dict[str, list] = {k: [] for k in ("rgb", "pressure_pa", "keypoints_px", "force_n", "command_pa", "stamp_s")}
    t0, tick = cell.observe(wrist=False, overhead=False).stamp_s, 0
    while True:
        obs = cell.observe(wrist=tick % every == 0, overhead=False)
        t = obs.stamp_s - t0
        if t > length_s:
            break
        if moves and t >= moves[0][0]:
            offset = moves.pop(0)[1]
            arm.go(Pose(tuple(np.array(grasp.position) + offset), grasp.orientation), CARRY_LIMITS)
        if gentle is not None:
            height = gentle.moves(t)
            if height is not None and height != lifted:
                lifted = height
                arm.go(Pose(tuple(np.array(grasp.position) + [0, 0, height]), grasp.orientation), CARRY_LIMITS)
            schedule_pa = gentle.update(t, obs.load_cell_force_n, cell.control_dt_s)
        else:
            schedule_pa = schedule(t)
        command = float(np.clip(schedule_pa, 0.0, cell.gripper.pressure_max_pa))
        if obs.wrist is not None:
            frames["rgb"].append(obs.wrist.rgb)
            frames["pressure_pa"].append(obs.pressure_measured_pa)
            frames["keypoints_px"].append(project(obs.markers_m, obs.wrist).reshape(-1, 2))
            frames["force_n"].append(obs.load_cell_force_n)
            frames["command_pa"].append(command)
            frames["stamp_s"].append(t)
        cell.act(Command(arm.tick(), command))
        cell.step()
        tick += 1
    out = {k: np.asarray(v, dtype=np.uint8 if k == "rgb" else np.float32) for k, v in frames.items()}
    out["contact"] = out["force_n"] > CONTACT_FORCE_N
    return out


def _work(spec: EpisodeSpec, root: str) -> tuple[EpisodeSpec, str, int, str, float]:
    start = time.perf_counter()
    arrays = run_episode(spec)
    rel, n, digest = write_shard(Path(root), spec.id, arrays)
    return spec, rel, n, digest, time.perf_counter() - start


def collect(out: Path, episodes: int | None, workers: int, seed: int = 0,
            log: Callable[[str], None] = lambda s: print(s, file=sys.stderr), suite: str = "seed000",
            engine: Engine | None = None, world: str = "clean") -> dict:
    """Collect a suite's first `episodes` episodes (in the clean cell or the real world) into `out`, skipping those
    already there."""
    dataset = ForceDataset(out, create=True, frame_hz=FRAME_HZ)
    wanted = protocol(seed, suite, world)[: episodes if episodes is not None else None]
    missing = set(dataset.missing([s.id for s in wanted], log))
    todo = [s for s in wanted if s.id in missing]
    log(f"collect: {len(wanted) - len(todo)} of {len(wanted)} episodes already in {out}; {len(todo)} to run on {workers} workers")
    frames, busy_s, start = 0, 0.0, time.perf_counter()
    tally = {"done": 0, "failed": 0}

    def on_done(d: Done) -> None:
        nonlocal frames, busy_s
        if d.error is not None:  # the episode is not in the manifest: the next resume collects it
            tally["failed"] += 1
            log(f"[{tally['done'] + tally['failed']}/{len(todo)}] {todo[d.index].id} FAILED: {d.error}")
            return
        spec, rel, n, digest, seconds = d.result
        dataset.add(spec.id, rel, n, digest, spec.meta())
        frames, busy_s = frames + n, busy_s + seconds
        tally["done"] += 1
        log(f"[{tally['done'] + tally['failed']}/{len(todo)}] {spec.id}: {n} frames, {frames / busy_s:.1f} frames/s "
            f"per worker, {frames / (time.perf_counter() - start):.1f} frames/s in all")

    if todo:
        (engine or LocalEngine(workers)).run(_star_work, [(s, str(out)) for s in todo], on_done)
    wall = time.perf_counter() - start
    report = {"episodes": len(dataset.episodes), "new_episodes": tally["done"], "failed_episodes": tally["failed"],
              "new_frames": frames,
              "frames_per_s_per_worker": frames / busy_s if busy_s else 0.0,
              "frames_per_s": frames / wall if todo else 0.0, "workers": workers, "out": str(out), "machine": machine()}
    if todo:  # the throughput the report quotes: of the last run that collected anything
        (out / "collection.json").write_text(json.dumps(report, indent=1))
    return report


def _star_work(args: tuple[EpisodeSpec, str]) -> tuple[EpisodeSpec, str, int, str, float]:
    return _work(*args)
