"""Read a GripCell recording back with rerun's own reader and summarise it."""

from __future__ import annotations

import json
import re
import warnings
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from rerun.chunk import RrdReader


class RecordingError(ValueError):
    """A recording that is missing, corrupt, or not a GripCell run."""


@dataclass
class RecordingSummary:
    """What `gripcell inspect` prints."""

    scenario: str
    outcome: str
    reason: str
    states: dict[str, float]  # sim seconds in each state
    peak_force_true_n: float
    force_limit_n: float
    grip_range: tuple[float, float]  # the actuator's command and reading, in grip_unit
    sim_time_s: float
    entities: list[str] = field(default_factory=list)
    force_source: str = ""
    broken: bool = False
    overshoot_pct: float | None = None  # peak true force over the target from contact to release (%)
    slips: int = 0
    fault: str | None = None
    events: list[str] = field(default_factory=list)  # slips and faults, as the state log has them
    gripper: str = ""
    chosen_by: str = ""
    grip_unit: str = "kPa"
    finished: bool = True  # False: the run was interrupted (or killed) before it wrote its summary

    def text(self) -> str:
        lines = [
            f"scenario   {self.scenario}",
            f"outcome    {self.outcome}: {self.reason}" + ("" if self.finished else " [UNFINISHED recording]"),
            f"sim time   {self.sim_time_s:.2f} s",
        ]
        if self.gripper:
            lines.append(f"gripper    {self.gripper} ({'chosen by the planner' if self.chosen_by == 'planner' else 'as asked'})")
        if np.isfinite(self.force_limit_n):
            lines += [f"peak force {self.peak_force_true_n:.2f} N (limit {self.force_limit_n:.2f} N, "
                      f"{'within' if self.peak_force_true_n <= self.force_limit_n else 'ABOVE'} the limit)",
                      f"actuator   {self.grip_range[0]:.2f} to {self.grip_range[1]:.2f} {self.grip_unit}"]
        lines.append("states     " + ", ".join(f"{k} {v:.2f} s" for k, v in self.states.items()))
        if self.force_source:
            over = f", overshoot {self.overshoot_pct:.1f} % over the target" if self.overshoot_pct is not None else ""
            lines.append(f"force      {self.force_source}{over}; object {'BROKE' if self.broken else 'whole'}; "
                         f"slips {self.slips}; sensing fault: {self.fault or 'none'}")
        lines += [f"event      {e}" for e in self.events]
        return "\n".join(lines)


_TRANSITION = re.compile(r"^(\w+) -> (\w+): (.*)$")


def read_recording(path: Path) -> dict[str, list[tuple[float | None, Any]]]:
    """Every logged value: entity path -> [(sim_time s or None for static, value)]."""
    if not path.is_file():
        raise RecordingError(f"{path}: no such recording")
    chunks, cut_off = _chunks(path)
    data: dict[str, list[tuple[float | None, Any]]] = defaultdict(list)
    if cut_off:
        data["run/unfinished"] = [(None, ["the file is cut off: the run was killed before it closed its recording"])]
    for chunk in chunks:
        batch = chunk.to_record_batch()
        names = batch.schema.names
        value_cols = [n for n in names if n.endswith((":scalars", ":text"))]
        if not value_cols:
            if chunk.entity_path.startswith("/"):
                data.setdefault(chunk.entity_path.lstrip("/"), [])
            continue
        times = None
        if "sim_time" in names:
            times = batch.column("sim_time").cast("int64").to_numpy(zero_copy_only=False) / 1e9
        values = batch.column(value_cols[0]).to_pylist()
        entity = chunk.entity_path.lstrip("/")
        for i, v in enumerate(values):
            data[entity].append((None if times is None else float(times[i]), v))
    return data


def _chunks(path: Path) -> tuple[list, bool]:
    """The file's chunks, and whether it ends early (a killed run): what was written before the cut is kept."""
    chunks = []
    try:
        with warnings.catch_warnings():  # a file without its footer is read by a whole-file scan: no need to warn
            warnings.simplefilter("ignore")
            for chunk in RrdReader(path).stream():
                chunks.append(chunk)
    except Exception as err:  # rerun raises a variety of errors on bad files
        if not chunks:  # rerun's reader checks the whole file before it yields anything
            why = str(err).splitlines()[0][:120] if str(err) else type(err).__name__
            raise RecordingError(f"{path}: not a readable Rerun recording, cut off or corrupt ({why})") from None
        return chunks, True
    return chunks, False


def summarise(path: Path) -> RecordingSummary:
    """Summarise a GripCell recording; RecordingError for anything that is not one."""
    data = read_recording(path)
    if "run/name" not in data:
        raise RecordingError(f"{path}: not a GripCell recording (no run/name entity)")
    summary = _static_text(data, "run/summary")
    result = json.loads(summary) if summary else {}
    force = _series(data, "force/true")
    limit = _series(data, "force/limit")
    pressure = np.concatenate([_series(data, "grip/measured"), _series(data, "grip/command")])
    end = max((t for rows in data.values() for t, _ in rows if t is not None), default=0.0)
    return RecordingSummary(
        scenario=_static_text(data, "run/name") or "?",
        outcome=result.get("outcome", "unfinished"),
        reason=result.get("reason", _static_text(data, "run/unfinished") or "the run did not write its summary"),
        finished="run/unfinished" not in data and bool(result),
        states=_state_times(data.get("state", []), end),
        peak_force_true_n=float(force.max()) if force.size else 0.0,
        force_limit_n=float(limit.max()) if limit.size else float("nan"),
        grip_range=(float(pressure.min()), float(pressure.max())) if pressure.size else (0.0, 0.0),
        gripper=result.get("gripper", ""),
        chosen_by=result.get("chosen_by", ""),
        grip_unit=result.get("grip_unit", "kPa"),
        sim_time_s=end,
        entities=sorted(data),
        force_source=result.get("force_source", ""),
        broken=bool(result.get("broken", False)),
        overshoot_pct=result.get("overshoot_pct"),
        slips=int(result.get("slips", 0)),
        fault=result.get("fault"),
        events=[f"{t:.2f} s {kind}: {text}" for t, kind, text in result.get("events", [])],
    )


def _static_text(data: dict, entity: str) -> str | None:
    rows = data.get(entity, [])
    return rows[-1][1][0] if rows and rows[-1][1] else None


def _series(data: dict, entity: str) -> np.ndarray:
    rows = [v for _, v in data.get(entity, []) if v]
    return np.array([x for v in rows for x in v], dtype=float) if rows else np.zeros(0)


def _state_times(rows: list[tuple[float | None, Any]], end: float) -> dict[str, float]:
    """Seconds in each state from the logged transitions 'a -> b: reason'."""
    entries = []
    for t, v in sorted(rows, key=lambda r: r[0] or 0.0):
        m = _TRANSITION.match(v[0]) if v else None
        if m and t is not None:
            entries.append((t, m.group(2)))
    states: dict[str, float] = defaultdict(float)
    for (t, state), nxt in zip(entries, entries[1:] + [(end, None)]):
        states[state] += max(nxt[0] - t, 0.0)
    return dict(states)


def table_row(name: str, s: RecordingSummary) -> str:
    """One recording as a Markdown table row, for a folder compared side by side."""
    limit = f"{s.force_limit_n:.2f}" if np.isfinite(s.force_limit_n) else "-"
    outcome = s.outcome if s.finished else f"{s.outcome} (UNFINISHED)"
    return (f"| {name} | {s.gripper or '?'} | {outcome} | {s.sim_time_s:.1f} | {s.peak_force_true_n:.2f} | {limit} | "
            f"{s.slips} | {s.reason[:60]} |")
