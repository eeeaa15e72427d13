"""The loop's cameras as a real camera delivers them: frames triggered at one control tick reach the controller a
camera period later, rendered on the control core (sequential) or on the other core (pipelined).

    control core:  physics ─ trigger(tick) ──────────────── deliver(tick + latency) ─ estimate ─ control ─ ...
                               │ scene state (poses, joints)            ▲ Shot (frames, stamped at the trigger)
    worker process:            └──> its own SimCell of the same config: show(scene), render ──┘

The worker (`python -m sim_cell._render_worker`) builds its own cell from the same `CellConfig` (the same bodies,
visuals and seed) and, for each trigger, poses it as the scene state says and renders: its frames are the control
core's pixel for pixel (tests/sim_cell/test_camera_stream.py). Both ways deliver the same frames at the same ticks,
so a run's outcome does not depend on which renders. A worker that fails or falls silent is dropped with one line on
stderr: its pending frames are lost (as a camera's dropped frames, which the controller's sensor checks see) and the
control core renders from then on.
"""

from __future__ import annotations

import dataclasses
import os
import pickle
import subprocess
import sys
from collections import deque
from dataclasses import dataclass
from multiprocessing.connection import Connection
from pathlib import Path

from sim_cell.interface import Shot
from sim_cell.world import CellConfig, SimCell

WORKER_TIMEOUT_S = 10.0  # a worker that has not answered a frame in this long is taken for dead (s)
READY = "ready"


class _Worker:
    """A render process holding a mirror of the cell; one request in flight at a time."""

    def __init__(self, config: CellConfig) -> None:
        root = str(Path(__file__).resolve().parent.parent)  # this checkout's sim_cell, wherever the loop runs from
        env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in (root, os.environ.get("PYTHONPATH")) if p)}
        self._proc = subprocess.Popen([sys.executable, "-m", "sim_cell._render_worker"], stdin=subprocess.PIPE,
                                      stdout=subprocess.PIPE, cwd=root, env=env)
        self._send = Connection(os.dup(self._proc.stdin.fileno()), readable=False)
        self._recv = Connection(os.dup(self._proc.stdout.fileno()), writable=False)
        self._proc.stdin.close()
        self._proc.stdout.close()
        self.ready = False
        self.busy = False
        try:
            self._send.send(dataclasses.replace(config, fault=None, pull=None, gui=False))
        except Exception:
            self.close()
            raise

    def idle(self) -> bool:
        """Built and not rendering (checks for the ready message without waiting)."""
        if not self.ready and self._recv.poll():
            message = self._recv.recv()
            if message != READY:
                raise RuntimeError(f"the render worker could not build its cell: {message}")
            self.ready = True
        return self.ready and not self.busy

    def submit(self, scene: object, wrist: bool, overhead: bool) -> None:
        self._send.send((scene, wrist, overhead))
        self.busy = True

    def result(self) -> Shot:
        if not self._recv.poll(WORKER_TIMEOUT_S):
            raise TimeoutError(f"the render worker sent no frame in {WORKER_TIMEOUT_S:.0f} s")
        answer = self._recv.recv()
        if isinstance(answer, str):  # its frame is lost: still counted busy, as a dropped frame
            raise RuntimeError(f"the render worker failed: {answer}")
        self.busy = False
        return answer

    def close(self) -> None:
        """End the worker now: it holds nothing worth waiting for (a frame in flight is not wanted any more)."""
        for conn in (self._send, self._recv):
            conn.close()
        self._proc.terminate()
        try:
            self._proc.wait(timeout=5.0)
        except subprocess.TimeoutExpired:
            self._proc.kill()
            self._proc.wait()


@dataclass
class _Pending:
    """A trigger's shot on its way to the controller."""

    due: int  # the tick it is delivered at
    shot: Shot  # what this core rendered, and the markers' true positions at the trigger
    at_worker: str | None  # the frame the worker is rendering ("wrist" or "overhead"); None: none


class CameraStream:
    """The cell's wrist and overhead frames, delivered `latency_ticks` control ticks after their trigger.

    pipelined: a worker process on the other core renders one frame of each trigger when it is free, the costlier
    one (the overhead frame where both are asked for: the arm is in its view, 8 to 10 ms, against 5 to 7 ms for a
    wrist frame), this core the other. Use as a context manager."""

    def __init__(self, cell: SimCell, latency_ticks: int, pipelined: bool) -> None:
        self._cell = cell
        self.latency_ticks = latency_ticks
        self.pipelined = pipelined
        self._pending: deque[_Pending] = deque()
        self._worker = _start_worker(cell.config) if pipelined else None
        self.rendered_here = 0  # frames rendered on the control core
        self.rendered_there = 0  # ... by the worker
        self.dropped = 0  # frames lost with a failed worker

    def trigger(self, tick: int, wrist: bool, overhead: bool) -> None:
        """Take the frames asked for at this tick (nothing when neither is)."""
        if not (wrist or overhead):
            return
        there = ("overhead" if overhead else "wrist") if self._worker_free() else None
        if there is not None:
            try:
                self._worker.submit(self._cell.scene(), there == "wrist", there == "overhead")
            except OSError as err:  # it died since it said it was free: this core renders it
                self._drop_worker(err)
                there = None
        here = self._cell.shoot(wrist and there != "wrist", overhead and there != "overhead")
        if there == "wrist":
            here = dataclasses.replace(here, markers_m=self._cell.markers())
        self._pending.append(_Pending(tick + self.latency_ticks, here, there))
        self.rendered_there += there is not None
        self.rendered_here += (wrist + overhead) - (there is not None)

    def deliver(self, tick: int) -> Shot | None:
        """The shot whose latency ends at this tick, if any (waiting for the worker's frame if need be)."""
        if not self._pending or self._pending[0].due > tick:
            return None
        pending = self._pending.popleft()
        if pending.at_worker is None:
            return pending.shot
        try:
            frame = getattr(self._worker.result(), pending.at_worker)
        except (OSError, EOFError, RuntimeError, TimeoutError, pickle.UnpicklingError) as err:
            self._drop_worker(err)
            return _without(pending.shot, pending.at_worker)
        return dataclasses.replace(pending.shot, **{pending.at_worker: frame})

    def _worker_free(self) -> bool:
        if self._worker is None:
            return False
        try:
            return self._worker.idle()
        except (OSError, EOFError, RuntimeError, pickle.UnpicklingError) as err:
            self._drop_worker(err)
            return False

    def _drop_worker(self, err: BaseException) -> None:
        """The worker failed: the frame it had is lost, as a camera's dropped frame, and this core renders from
        here."""
        print(f"gripcell: camera worker dropped ({err}); rendering on the control core from here", file=sys.stderr)
        self.dropped += self._worker.busy
        self._pending = deque(dataclasses.replace(p, shot=_without(p.shot, p.at_worker), at_worker=None)
                              for p in self._pending)
        self._worker.close()
        self._worker = None

    def close(self) -> None:
        if self._worker is not None:
            self._worker.close()
            self._worker = None

    def __enter__(self) -> CameraStream:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _start_worker(config: CellConfig) -> _Worker | None:
    """A render worker for a cell of this config; None (with one line) where no process can be started."""
    try:
        return _Worker(config)
    except Exception as err:  # noqa: BLE001 - no worker is no failure: this core renders
        print(f"gripcell: no camera worker ({err}); rendering on the control core", file=sys.stderr)
        return None


def _without(shot: Shot, lost: str | None) -> Shot:
    """A shot less a frame the worker lost (a lost wrist frame takes its markers with it)."""
    if lost == "wrist":
        return dataclasses.replace(shot, wrist=None, markers_m=None)
    return dataclasses.replace(shot, overhead=None) if lost == "overhead" else shot


def serve(channel_fd: int) -> None:
    """The worker: build the cell from the first message on stdin, then render each (scene, wrist, overhead) it is
    sent, answering on channel_fd, until the loop closes the channel."""
    out = Connection(channel_fd, readable=False)
    inbox = Connection(os.dup(0), writable=False)
    try:
        _render_for(inbox, out)
    except (EOFError, BrokenPipeError):  # the loop is done with us
        return


def _render_for(inbox: Connection, out: Connection) -> None:
    try:
        cell = SimCell(inbox.recv())
    except (EOFError, BrokenPipeError):
        raise
    except Exception as err:  # noqa: BLE001 - whatever stops the build goes back to the loop as one line
        out.send(f"{type(err).__name__}: {err}")
        return
    out.send(READY)
    with cell:
        while True:
            scene, wrist, overhead = inbox.recv()
            try:
                cell.show(scene)
                shot = cell.shoot(wrist, overhead, labels=False)  # the control core takes the markers itself
            except Exception as err:  # noqa: BLE001 - one line back, the loop renders on
                out.send(f"{type(err).__name__}: {err}")
                return
            out.send(shot)
