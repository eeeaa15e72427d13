"""Import pybullet without its build banner (it would corrupt `--json` output and error lines)."""

from __future__ import annotations

import ctypes
import os
import sys


def _quiet_import():  # noqa: ANN202
    sys.stdout.flush()
    sys.stderr.flush()
    saved = {fd: os.dup(fd) for fd in (1, 2)}
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        for fd in saved:
            os.dup2(devnull, fd)
        import pybullet

        return pybullet
    finally:
        ctypes.CDLL(None).fflush(None)  # the banner sits in C's stdio buffers until flushed
        for fd, copy in saved.items():
            os.dup2(copy, fd)
            os.close(copy)
        os.close(devnull)


pb = _quiet_import()
