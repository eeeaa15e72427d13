"""Open a recording in the Rerun viewer, native or web."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path


def rerun_cli() -> str:
    """The `rerun` executable that came with the installed rerun-sdk."""
    beside = Path(sys.executable).parent / "rerun"
    return str(beside) if beside.exists() else (shutil.which("rerun") or "rerun")


def web_command(path: Path, web_port: int, grpc_port: int) -> list[str]:
    """The command that serves the web viewer and the recording on 127.0.0.1."""
    return [
        rerun_cli(), "--serve-web", "--bind", "127.0.0.1", "--web-viewer-port", str(web_port),
        "--port", str(grpc_port), str(path),
    ]


def web_url(web_port: int, grpc_port: int) -> str:
    """The address a browser opens to see the served recording (WebGL renderer: works headless)."""
    return f"http://127.0.0.1:{web_port}/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A{grpc_port}%2Fproxy&renderer=webgl"


def _interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def view(path: Path, web: bool, web_port: int = 9090, grpc_port: int = 9876) -> int:
    """Open the recording; with web, serve it until interrupted and print the address."""
    if not web:
        return subprocess.call([rerun_cli(), str(path)])
    proc = subprocess.Popen(web_command(path, web_port, grpc_port), stderr=subprocess.DEVNULL, start_new_session=True)
    signal.signal(signal.SIGTERM, _interrupt)  # a terminated `gripcell view` takes its server with it
    print(f"serving {path} at {web_url(web_port, grpc_port)} (Ctrl-C stops)", flush=True)
    try:
        return proc.wait()
    except KeyboardInterrupt:
        os.killpg(proc.pid, signal.SIGTERM)  # the launcher and the viewer binary it started
        return 0
