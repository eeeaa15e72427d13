"""Exit codes, the one-line error every command reports bad input with, and signals as a clean stop."""

from __future__ import annotations

import signal
from types import FrameType

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT, EXIT_INTERRUPTED = 0, 1, 2, 130


class BadInput(Exception):
    """Input the command cannot use: printed as one line, exit 2."""


class Interrupted(BaseException):
    """SIGINT or SIGTERM arrived: the command unwinds (its recording is closed and kept), then exits 128 + signal.

    A BaseException, like KeyboardInterrupt, so that no `except Exception` on the way swallows it."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum

    @property
    def exit_code(self) -> int:
        return 128 + self.signum


def stop_on_signals() -> None:
    """SIGINT and SIGTERM raise Interrupted in the main thread; once one has, both are ignored while it unwinds."""

    def handler(signum: int, frame: FrameType | None) -> None:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        raise Interrupted(signum)

    signal.signal(signal.SIGINT, handler)
    signal.signal(signal.SIGTERM, handler)
