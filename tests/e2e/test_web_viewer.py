"""The default recording opens in the real Rerun web viewer in headless Debian Chromium.

Needs Debian's `chromium` package (installed by .ci/run) and the `playwright` package
driving it; never a downloaded browser. The screenshot is kept in test-artifacts/.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import time
from pathlib import Path

import numpy as np
from playwright.sync_api import sync_playwright

from app.run.viewer import web_command, web_url
from tests.conftest import HANG_GUARD_S

CHROMIUM = "/usr/bin/chromium"
FLAGS = ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run", "--disable-background-networking",
         "--disable-component-update", "--disable-sync", "--use-angle=swiftshader", "--enable-unsafe-swiftshader"]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait_for_port(port: int, server: subprocess.Popen) -> None:
    """Until the viewer's web server accepts a connection (or it has died, or the hang guard passes)."""
    deadline = time.monotonic() + HANG_GUARD_S
    while time.monotonic() < deadline:
        assert server.poll() is None, "the web viewer's server exited"
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return
        time.sleep(0.2)
    raise AssertionError(f"the web viewer never listened on port {port}")


def _panes_have_content(png: Path) -> list[float]:
    import cv2

    img = cv2.imread(str(png))
    h, w = img.shape[:2]
    # Wrist camera, the 3D cell, the plots and state: each pane must show something.
    # The wrist camera (top left) must show its image, not the loading spinner.
    boxes = ((0.06, 0.45, 0.01, 0.22), (0.1, 0.9, 0.25, 0.6), (0.1, 0.9, 0.7, 0.98))
    panes = [img[int(h * y0): int(h * y1), int(w * x0): int(w * x1)] for y0, y1, x0, x1 in boxes]
    return [float(p.std()) for p in panes]


def test_default_recording_renders_in_web_viewer(default_run, artifacts: Path) -> None:  # noqa: ANN001
    _, rec = default_run
    assert Path(CHROMIUM).exists(), "Debian chromium is missing: apt-get install chromium"
    web_port, grpc_port = _free_port(), _free_port()
    # Its own session: the `rerun` launcher starts the real binary as a child, and both must go.
    server = subprocess.Popen(web_command(rec, web_port, grpc_port), stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL, start_new_session=True)
    shot = artifacts / f"web_viewer_default-{os.getpid()}.png"  # its own file: a second copy of the suite may run beside
    try:
        _wait_for_port(web_port, server)
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=FLAGS)
            page = browser.new_page(viewport={"width": 1600, "height": 900})
            page.goto(web_url(web_port, grpc_port), timeout=HANG_GUARD_S * 1000)
            page.wait_for_selector("canvas", timeout=HANG_GUARD_S * 1000)
            spreads, deadline = [], time.monotonic() + HANG_GUARD_S
            while time.monotonic() < deadline:  # 16 to 26 s on SwiftShader here quiet, far longer when loaded
                page.wait_for_timeout(5000)
                page.screenshot(path=str(shot), timeout=HANG_GUARD_S * 1000)  # a loaded machine renders slowly
                spreads = _panes_have_content(shot)
                if min(spreads) > 20.0:
                    break
            browser.close()
    finally:
        os.killpg(server.pid, signal.SIGTERM)
        server.wait(timeout=HANG_GUARD_S)
    assert shot.exists()
    assert min(spreads) > 20.0, f"a blueprint pane is blank (pixel spread per pane {np.round(spreads, 1)})"
