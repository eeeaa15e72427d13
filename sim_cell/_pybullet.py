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
GRAVITY_M_S2 = 9.81  # the gravity every cell sets, and what weights are reckoned with


class BoundClient:
    """pybullet's module functions bound to one physics client, for object builders."""

    def __init__(self, client: int) -> None:
        self._client = client

    def __getattr__(self, name: str):  # noqa: ANN204
        attr = getattr(pb, name)
        if callable(attr):
            return lambda *a, **k: attr(*a, physicsClientId=self._client, **k)
        return attr
