"""Which machine a measured figure came from."""

from __future__ import annotations

import os
import platform


def machine() -> str:
    """A short description of the machine a figure came from."""
    return f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}"
