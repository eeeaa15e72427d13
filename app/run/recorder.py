"""All Rerun logging lives here: the frame tree, the cameras, the signals and the blueprint.

Entity paths mirror the frame tree (world/arm/link3, world/gripper/finger0/joint1,
world/object), signals have their own roots (force/, pressure/, arm/joints/, state),
and every value is stamped on the `sim_time` and `tick` timelines.
"""

from __future__ import annotations

import json
import uuid
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from controllers.grasp import GraspState, Transition
from perception.force.sources import ForceEstimate
from sim_cell.interface import ACTUATOR_UNITS, Actuator, CameraFrame, Command, Observation, Pose, VisualShape, actuator_measured

STATES = [s.value for s in GraspState]
UNFINISHED = "the run stopped before its end (interrupted): what it recorded until then is kept"


def blueprint() -> rrb.Blueprint:
    """Cameras left, the cell in 3D in the middle, force, pressure and state on the right."""
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.Spatial2DView(name="wrist camera", origin="cameras/wrist/rgb"),
                rrb.Spatial2DView(name="overhead camera and the plan", origin="cameras/overhead/rgb"),
                rrb.Spatial2DView(name="overhead depth", origin="cameras/overhead/depth"),
                row_shares=[2, 1, 1],
            ),
            rrb.Spatial3DView(name="cell", origin="world"),
            rrb.Vertical(
                rrb.TimeSeriesView(name="grip force (N): raw, filtered ±2σ, true, limit, contact, slips", origin="force"),
                rrb.TimeSeriesView(name="grip actuator: command, measured (kPa, or N for the jaws)", origin="grip"),
                rrb.TextLogView(name="state", origin="state"),
            ),
            column_shares=[1, 2, 1.4],
        ),
        collapse_panels=True,
    )


class Recorder:
    """Writes one run to an .rrd file as it happens."""

    def __init__(self, path: Path, scenario_name: str, scenario_text: str, shown_as: Path | None = None) -> None:
        self.path = shown_as or path  # where the file ends up (app/run/recording_file.py writes it beside, then renames)
        self.rec = rr.RecordingStream("gripcell", recording_id=str(uuid.uuid4()))
        self.rec.save(str(path), default_blueprint=blueprint())
        self.rec.log("run/scenario", rr.TextDocument(scenario_text, media_type="text/plain"), static=True)
        self.rec.log("run/name", rr.TextDocument(scenario_name), static=True)
        self._signals = _ColumnBuffer(self.rec, _scalar_columns)
        self._frames = _ColumnBuffer(self.rec, _transform_columns, prefix="world/")
        self._raw_stamp_s: float | None = None  # the stamp of the last raw estimate logged (s)
        self._physics_stamp_s: float | None = None  # ... and of the last physics estimate (s)
        self._images = {path: _ImageColumns(self.rec, path) for path in
                        ("cameras/wrist/rgb", "cameras/overhead/rgb", "cameras/overhead/depth")}

    def log_setup(self, shapes: list[VisualShape], force_limit_n: float, target_n: float, actuator: Actuator) -> None:
        """Static scene: world axes, the geometry of every frame, series names."""
        log = self.rec.log
        log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        for i, s in enumerate(shapes):
            path = f"world/{s.frame}/visual{i}"
            log(path, rr.Transform3D(translation=s.local.position, quaternion=rr.Quaternion(xyzw=s.local.orientation)), static=True)
            log(path, _geometry(s), static=True)
        log("force/true", rr.SeriesLines(names="true (load cell)", colors=[40, 40, 40], widths=2), static=True)
        log("force/raw", rr.SeriesPoints(names="raw estimate", colors=[150, 150, 230], marker_sizes=1.5), static=True)
        log("force/physics", rr.SeriesPoints(names="physics estimate (joints' deflection)", colors=[230, 150, 40],
                                             marker_sizes=1.5), static=True)
        log("force/estimate", rr.SeriesLines(names="filtered estimate", colors=[30, 120, 230]), static=True)
        log("force/slip", rr.SeriesPoints(names="slip", colors=[230, 0, 160], markers="cross", marker_sizes=6),
            static=True)
        log("force/break", rr.SeriesPoints(names="object broke", colors=[200, 0, 0], markers="asterisk",
                                           marker_sizes=8), static=True)
        log("force/limit", rr.SeriesLines(names="limit", colors=[220, 30, 30], widths=2), static=True)
        log("force/target", rr.SeriesLines(names="target", colors=[30, 170, 60]), static=True)
        log("force/estimate_band", rr.SeriesLines(names=["filtered -2 sigma", "filtered +2 sigma"],
                                                  colors=[[150, 190, 240]] * 2), static=True)
        log("force/contact", rr.SeriesLines(names="contact (0/1)", colors=[250, 160, 0]), static=True)
        unit, self._grip_scale = ACTUATOR_UNITS[actuator]
        log("grip/command", rr.SeriesLines(names=f"{actuator.value} command ({unit})", colors=[120, 60, 200]), static=True)
        log("grip/measured", rr.SeriesLines(names=f"{actuator.value} measured ({unit})", colors=[230, 120, 30]), static=True)
        self._limit, self._target, self._actuator = force_limit_n, target_n, actuator

    def log_tick(self, tick: int, obs: Observation, est: ForceEstimate, cmd: Command, state: GraspState,
                 target_n: float) -> None:
        """One control tick: signals every tick (batched), frames and images when the observation has them."""
        estimate = est.value_n if np.isfinite(est.value_n) else np.nan
        band = 2.0 * est.sigma_n if np.isfinite(est.variance_n2) else np.nan
        self._signals.add(tick, obs.stamp_s, {
            "force/true": obs.load_cell_force_n,
            "force/estimate": estimate,
            "force/estimate_band": [estimate - band, estimate + band],
            "force/limit": self._limit,
            "force/target": target_n if target_n > 0 else self._target,
            "force/contact": 1.0 if est.contact else 0.0,
            "grip/command": cmd.grip * self._grip_scale,
            "grip/measured": actuator_measured(obs, self._actuator) * self._grip_scale,
            "state/index": float(STATES.index(state.value)),
            "arm/joints/measured": obs.arm_q,
            "arm/joints/setpoint": cmd.arm.q if cmd.arm is not None else np.full(len(obs.arm_q), np.nan),
        })
        rec = self.rec
        if np.isfinite(est.raw_n) and est.stamp_s != self._raw_stamp_s:  # a fresh raw estimate, at camera rate
            self._raw_stamp_s = est.stamp_s
            rec.set_time("tick", sequence=tick)
            rec.set_time("sim_time", duration=est.stamp_s)  # when its frame was taken
            rec.log("force/raw", rr.Scalars(est.raw_n))
        if np.isfinite(est.physics_n) and est.stamp_s != self._physics_stamp_s:  # the joints' deflection's, per frame
            self._physics_stamp_s = est.stamp_s
            rec.set_time("tick", sequence=tick)
            rec.set_time("sim_time", duration=est.stamp_s)
            rec.log("force/physics", rr.Scalars(est.physics_n))
        if obs.frames is not None:
            self._frames.add(tick, obs.stamp_s, obs.frames)
        # A frame reaches the controller a camera period after it was taken: on `sim_time` it stands at its taking,
        # on `tick` at the tick the controller got it. Raw pixels (exact, for later training; the web viewer would
        # decode JPEG lazily), sent as columns like the signals.
        if obs.wrist is not None:
            self._images["cameras/wrist/rgb"].add(tick, obs.wrist.stamp_s, obs.wrist.rgb)
            if est.keypoints_uv is not None and est.stamp_s == obs.wrist.stamp_s:  # what the joint network saw
                rec.set_time("tick", sequence=tick)
                rec.set_time("sim_time", duration=obs.wrist.stamp_s)
                h, w = obs.wrist.rgb.shape[:2]
                rec.log("cameras/wrist/rgb/joints", rr.Points2D(est.keypoints_uv * [w, h], radii=1.5, colors=[255, 255, 255]))
        if obs.overhead is not None:
            self._images["cameras/overhead/rgb"].add(tick, obs.overhead.stamp_s, obs.overhead.rgb)
            if obs.overhead.depth is not None:
                self._images["cameras/overhead/depth"].add(tick, obs.overhead.stamp_s, obs.overhead.depth)

    def log_plan(self, choice: Any, overhead: CameraFrame | None, tick: int = 0) -> None:
        """The plan on the overhead frame it was made on: each gripper's top rectangles with their scores, the side
        grasp as its squeeze line, and each gripper's verdict (a `perception.grasp.choice.Choice`). A regrasp's plan
        (tick > 0) goes on the same timeline, its verdict into the state log."""
        if overhead is None:
            return
        self.rec.set_time("tick", sequence=tick)
        self.rec.set_time("sim_time", duration=overhead.stamp_s)
        rects = {name: c.rects for name, c in choice.candidates.items() if c.rects}
        log_plan(self.rec, "cameras/overhead/plan", overhead.rgb, rects)
        lines = [f"chosen: {choice.plan.gripper} (P {choice.plan.confidence:.2f}), planned in {choice.plan_s:.2f} s"]
        lines += [f"- {name}: {c.why}" for name, c in choice.candidates.items()]
        if tick > 0:
            self.rec.log("state", rr.TextLog("regrasp " + "; ".join(lines), level=rr.TextLogLevel.INFO))
            return
        self.rec.log("plan/choice", rr.TextDocument("\n".join(lines), media_type="text/markdown"), static=True)
        p = choice.plan
        self.rec.log("world/plan", rr.Arrows3D(origins=[[p.x_m, p.y_m, p.top_z_m + 0.01]],
                                               vectors=[[0.05 * np.cos(p.yaw_rad), 0.05 * np.sin(p.yaw_rad), 0.0]],
                                               colors=[[40, 200, 40]], labels=[f"{p.gripper} grasp"]), static=True)

    def log_event(self, stamp_s: float, kind: str, text: str, force_n: float) -> None:
        """A slip (marked on the force plot) or a sensing fault (a warning in the state log)."""
        self.rec.set_time("sim_time", duration=stamp_s)
        if kind == "slip":
            self.rec.log("force/slip", rr.Scalars(force_n if np.isfinite(force_n) else 0.0))
        self.rec.log("state", rr.TextLog(text, level=rr.TextLogLevel.WARN))

    def log_break(self, stamp_s: float, force_n: float, break_force_n: float | None) -> None:
        """The object broke: a mark on the force plot, an error in the state log, the object shown broken."""
        self.rec.set_time("sim_time", duration=stamp_s)
        self.rec.log("force/break", rr.Scalars(force_n))
        self.rec.log("state", rr.TextLog(f"object broke: true force {force_n:.2f} N above its {break_force_n} N",
                                         level=rr.TextLogLevel.ERROR))
        self.rec.log("world/object/broken", rr.Points3D([[0, 0, 0]], radii=0.03, colors=[[90, 13, 13, 200]],
                                                         labels=["broken"]))

    def log_transition(self, t: Transition, tick: int) -> None:
        """A state change, at its own time and tick (the signals go out as columns and set no time of their own)."""
        self.rec.set_time("tick", sequence=tick)
        self.rec.set_time("sim_time", duration=t.stamp_s)
        level = rr.TextLogLevel.ERROR if t.target is GraspState.FAILED else rr.TextLogLevel.INFO
        text = f"{t.source.value} -> {t.target.value}: {t.reason}"
        self.rec.log("state", rr.TextLog(text, level=level))

    def log_summary(self, summary: dict[str, Any]) -> None:
        """The run's result, readable by `gripcell inspect`."""
        self.rec.log("run/summary", rr.TextDocument(json.dumps(summary, indent=2), media_type="text/plain"), static=True)

    def close(self, finished: bool = True) -> None:
        """Flush and end the file (its footer is what `rerun rrd verify` checks); an unfinished run is marked so."""
        if not finished:
            self.rec.log("run/unfinished", rr.TextDocument(UNFINISHED), static=True)
        for buffer in (self._signals, self._frames, *self._images.values()):
            buffer.flush()
        self.rec.flush()
        self.rec.disconnect()


class _ColumnBuffer:
    """The same entities' values at each tick, gathered and sent as columns every `every` ticks and on `flush`: far
    cheaper than a log per entity and tick (one per frame and tick was a fifth of the loop's wall time). A tick with
    other entities than the ticks before it (a tool change: another head's frames) sends those first."""

    def __init__(self, rec: rr.RecordingStream, columns: Callable[[list[Any]], Any], prefix: str = "",
                 every: int = 30) -> None:
        """columns: an entity's rows to its component columns; prefix: put before every entity's name."""
        self._rec, self._columns, self._prefix, self._every = rec, columns, prefix, every
        self._ticks: list[int] = []
        self._times: list[float] = []
        self._rows: dict[str, list[Any]] = {}

    def add(self, tick: int, stamp_s: float, values: dict[str, Any]) -> None:
        if self._rows and values.keys() != self._rows.keys():
            self.flush()
        self._ticks.append(tick)
        self._times.append(stamp_s)
        for name, v in values.items():
            self._rows.setdefault(name, []).append(v)
        if len(self._ticks) >= self._every:
            self.flush()

    def flush(self) -> None:
        if not self._ticks:
            return
        indexes = [
            rr.TimeColumn("tick", sequence=np.array(self._ticks)),
            rr.TimeColumn("sim_time", duration=np.array(self._times)),
        ]
        for name, rows in self._rows.items():
            self._rec.send_columns(self._prefix + name, indexes=indexes, columns=self._columns(rows))
        self._ticks, self._times, self._rows = [], [], {}


class _ImageColumns:
    """One camera's images, sent as columns every 30 frames (a log per image cost 0.8 ms, a column 0.1 ms a frame):
    the image format (and a depth image's metres) logged once, static, each frame's raw buffer a row."""

    def __init__(self, rec: rr.RecordingStream, path: str) -> None:
        self._rec, self._path = rec, path
        self._shape: tuple[int, ...] | None = None
        self._buffer = _ColumnBuffer(rec, _image_columns)

    def add(self, tick: int, stamp_s: float, image: np.ndarray) -> None:
        if image.shape != self._shape:  # the first frame (or another size): its format, for every row after it
            self._buffer.flush()
            self._shape = image.shape
            h, w = image.shape[:2]
            if image.dtype == np.uint8:
                fmt = rr.components.ImageFormat(width=w, height=h, color_model="RGB", channel_datatype="U8")
                self._rec.log(self._path, rr.Image.from_fields(format=fmt), static=True)
            else:
                fmt = rr.components.ImageFormat(width=w, height=h, channel_datatype="F32")
                self._rec.log(self._path, rr.DepthImage.from_fields(format=fmt, meter=1.0), static=True)
        dtype = np.uint8 if image.dtype == np.uint8 else np.float32
        self._buffer.add(tick, stamp_s, {self._path: np.ascontiguousarray(image, dtype=dtype)})

    def flush(self) -> None:
        self._buffer.flush()


def _image_columns(rows: list[np.ndarray]) -> Any:
    """Images of one size and type as columns, each image's bytes a row: RGB (uint8) as images, a float32 depth
    image as depth, its four bytes a value viewed, not converted."""
    data = np.stack(rows)
    archetype = rr.Image if data.dtype == np.uint8 else rr.DepthImage
    return archetype.columns(buffer=data.view(np.uint8).reshape(len(rows), -1))


def _scalar_columns(rows: list[Any]) -> Any:
    """A signal's values (each a number or a vector, as long each tick) as scalar columns."""
    data = np.stack([np.atleast_1d(np.asarray(v, dtype=float)) for v in rows])
    if data.shape[1] == 1:
        return rr.Scalars.columns(scalars=data)
    return rr.Scalars.columns(scalars=data.ravel()).partition([data.shape[1]] * len(rows))


def _transform_columns(poses: list[Pose]) -> Any:
    """A frame's poses as transform columns."""
    return rr.Transform3D.columns(translation=np.array([p.position for p in poses]),
                                  quaternion=np.array([p.orientation for p in poses]))


def _geometry(s: VisualShape) -> Any:
    colour = [int(255 * c) for c in s.rgba]
    if s.kind == "mesh" and s.mesh_path and Path(s.mesh_path).suffix.lower() in (".obj", ".stl", ".glb", ".gltf"):
        return rr.Asset3D(path=s.mesh_path, albedo_factor=colour)
    if s.kind == "box":
        return rr.Boxes3D(half_sizes=[np.array(s.size) / 2], colors=[colour], fill_mode="solid")
    if s.kind == "sphere":
        return rr.Ellipsoids3D(half_sizes=[[s.size[0]] * 3], colors=[colour], fill_mode="solid")
    if s.kind == "cylinder":
        return rr.Cylinders3D(lengths=[s.size[0]], radii=[s.size[1]], colors=[colour], fill_mode="solid")
    return rr.Points3D([[0, 0, 0]], colors=[colour], radii=0.01)


def save_bench_report(path: Path, title: str, table_md: str, sources: dict[str, dict]) -> None:
    """A benchmark's results as a recording: the table as Markdown and one bar chart per metric, bars by source."""
    rec = rr.RecordingStream("gripcell", recording_id=str(uuid.uuid4()))
    rec.save(str(path))
    rec.log("bench/table", rr.TextDocument(f"# {title}\n\n{table_md}", media_type="text/markdown"), static=True)
    names = list(sources)
    rec.log("bench/sources", rr.TextDocument("bars, left to right: " + ", ".join(names)), static=True)
    for metric in ("success_rate", "breaks", "drops", "overshoot_pct", "false_contact_rate", "contact_recall"):
        values = np.array([float(sources[n].get(metric, np.nan)) for n in names])
        rec.log(f"bench/{metric}", rr.BarChart(np.nan_to_num(values)), static=True)
    rec.flush()
    rec.disconnect()


RECT_COLOURS = {"jamming": (40, 200, 40), "parallel": (40, 90, 240), "centroid": (230, 40, 40)}


def log_plan(rec: rr.RecordingStream, path: str, rgb: np.ndarray, rects: dict[str, list[tuple[Any, float]]],
             depth: np.ndarray | None = None) -> None:
    """An overhead frame with oriented rectangles per gripper (label: gripper and score).

    rects: gripper (or "centroid") -> [(GraspRect, score)], best first."""
    rec.log(f"{path}/rgb", rr.Image(rgb))
    if depth is not None:
        rec.log(f"{path}/depth", rr.DepthImage(depth, meter=1.0))
    for name, items in rects.items():
        if not items:
            continue
        strips = [np.vstack([r.corners(), r.corners()[:1]]) for r, _ in items]
        labels = [f"{name} {score:.2f}" for _, score in items]
        radii = [1.0 if k == 0 else 0.5 for k in range(len(items))]
        rec.log(f"{path}/rgb/{name}", rr.LineStrips2D(strips, colors=RECT_COLOURS.get(name, (255, 255, 0)),
                                                      labels=labels, radii=radii))


def save_planner_report(path: Path, report_md: str, table: dict, poses: list[dict]) -> None:
    """The planner evaluation as a recording: the report, G/H bar charts per category, every pose's plan."""
    from perception.grasp.rect import GraspRect

    rec = rr.RecordingStream("gripcell", recording_id=str(uuid.uuid4()))
    rec.save(str(path))
    rec.log("eval/report", rr.TextDocument(report_md, media_type="text/markdown"), static=True)
    cats = [c for c in table if table[c]["poses"]]
    rec.log("eval/categories", rr.TextDocument("bars, left to right: " + ", ".join(cats)), static=True)
    for method in ("jamming_learning", "jamming_centroid", "parallel_learning"):
        rec.log(f"eval/gh/{method}", rr.BarChart(np.nan_to_num([table[c][method]["gh"] for c in cats])), static=True)
    rec.log("eval/gh/auto", rr.BarChart(np.nan_to_num([table[c]["auto_gh"] for c in cats])), static=True)
    names = {"jamming_learning": "jamming", "parallel_learning": "parallel", "jamming_centroid": "centroid"}
    for k, p in enumerate(poses):
        rec.set_time("pose", sequence=k)
        rects = {names[m]: [(GraspRect(*v["rect"]), float(v["gh"]))] for m, v in p["methods"].items() if v["rect"]}
        log_plan(rec, "eval/overhead", p["rgb"], rects)
        rec.log("eval/pose", rr.TextLog(f"{p['object']} pose {p['trial']} ({p['category']}): auto picked "
                                        f"{p['chosen']}; held: " + ", ".join(f"{m} {v['gh']}" for m, v in p['methods'].items())))
    rec.flush()
    rec.disconnect()
