"""A recording's file on disk: written beside its target under a lock, renamed into place when the run ends.

    reserve(target) -> .<name>.partial (locked) -> the run writes it -> commit(): <name>   (or discard(): nothing)

A run that is interrupted still commits (its recorder marks it unfinished first), a run refused for bad input
discards, and a process killed outright (SIGKILL, power) leaves only the hidden partial, which the next run
on that target takes over. Two runs on one target cannot both write: the second finds the lock held and is
refused; an existing recording is never replaced unless the user asks (`--force`).
"""

from __future__ import annotations

import fcntl
import os
import time
from pathlib import Path


class RecordingTargetError(ValueError):
    """A recording target that cannot be used: one line naming it and why."""


class RecordingFile:
    """One run's hold on a recording target; use `partial` while writing, then `commit()` or `discard()`."""

    def __init__(self, target: Path, overwrite: bool = False) -> None:
        self.target = target
        self.partial = target.with_name(f".{target.name}.partial")
        self._overwrite = overwrite
        self._fd: int | None = None
        self._check_target()
        try:
            target.parent.mkdir(parents=True, exist_ok=True)
            self._fd = os.open(self.partial, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as err:
            raise RecordingTargetError(f"cannot write recording {target}: {err.strerror}") from None
        try:
            fcntl.flock(self._fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(self._fd)
            self._fd = None
            raise RecordingTargetError(f"another run is writing recording {target}: give another --record path") from None
        os.ftruncate(self._fd, 0)  # a partial left by a killed run is taken over
        self._check_writable()

    def _check_target(self) -> None:
        t = self.target
        if "\0" in str(t):
            raise RecordingTargetError("a recording path cannot hold a NUL byte")
        if t.suffix != ".rrd":
            raise RecordingTargetError(f"a recording path ends in .rrd, got {str(t)[:200]}")
        if t.exists() and not t.is_file():
            raise RecordingTargetError(f"cannot write recording {t}: it exists and is not a regular file")
        if t.exists() and not self._overwrite:
            raise RecordingTargetError(f"recording {t} exists: give another --record path, or --force to replace it")

    def _check_writable(self) -> None:
        """A byte written and taken back: a full or read-only disk is found before the run, not after it."""
        try:
            os.write(self._fd, b"\0")
            os.fsync(self._fd)
            os.ftruncate(self._fd, 0)
        except OSError as err:
            self.discard()
            raise RecordingTargetError(f"cannot write recording {self.target}: {err.strerror}") from None

    def commit(self) -> Path:
        """Move the finished (or interrupted, marked unfinished) recording to its target; the target."""
        if self._fd is None:
            return self.target
        try:
            if self.partial.stat().st_size == 0:  # nothing was recorded: leave no empty file
                self.discard()
                return self.target
            if self._overwrite:
                os.replace(self.partial, self.target)
            else:
                os.link(self.partial, self.target)  # fails rather than replace a file that appeared meanwhile
                os.unlink(self.partial)
        except FileExistsError:
            self._release()
            raise RecordingTargetError(f"recording {self.target} appeared during the run: this run's is kept as "
                                       f"{self.partial}") from None
        self._release()
        return self.target

    def discard(self) -> None:
        """Remove the partial recording: the run was refused before it produced anything worth keeping."""
        if self._fd is not None:
            self.partial.unlink(missing_ok=True)
            self._release()

    def _release(self) -> None:
        if self._fd is not None:
            os.close(self._fd)  # closing drops the lock
            self._fd = None


def reserve(record: Path | None, name: str, overwrite: bool = False) -> RecordingFile:
    """The user's `--record` target (never replaced unless `overwrite`), or a fresh `recordings/<name>-<time>.rrd`."""
    if record is not None:
        return RecordingFile(record, overwrite=overwrite)
    stem = Path("recordings") / f"{name}-{time.strftime('%Y%m%d-%H%M%S')}"
    for n in range(1, 100):
        target = stem.with_name(stem.name + (f"-{n}" if n > 1 else "") + ".rrd")
        if not target.exists() and not target.with_name(f".{target.name}.partial").exists():
            return RecordingFile(target)
    raise RecordingTargetError(f"no free recording name {stem}-N.rrd")
