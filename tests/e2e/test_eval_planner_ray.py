"""`gripcell eval planner --ray` gives the local pool's per-pose outcomes, and a stopped evaluation resumes."""

from __future__ import annotations

import json
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.conftest import HANG_GUARD_S

ARGS = ("eval", "planner", "--objects", "2", "--trials", "3", "--hold-s", "1", "--no-shapes", "--workers", "2")
TIMING = {"plan_s"}


def _poses(out: Path) -> list[str]:
    records = json.loads((out / "planner.json").read_text())["pose_results"]
    return [json.dumps({k: v for k, v in r.items() if k not in TIMING}, sort_keys=True) for r in records]


def _rows(db: Path) -> int:
    if not db.exists():
        return 0
    with sqlite3.connect(db, timeout=60) as con:
        return con.execute("SELECT count(*) FROM runs").fetchone()[0]


@pytest.mark.slow  # two small evaluations and a local Ray cluster; CI's slow step runs it
def test_eval_planner_on_ray_matches_the_local_pool_pose_by_pose_and_resumes_after_a_stop(tmp_path: Path) -> None:
    local = subprocess.run([sys.executable, "-m", "app.cli", *ARGS, "--out", str(tmp_path / "local")],
                           capture_output=True, text=True, timeout=HANG_GUARD_S)
    assert local.returncode == 0, local.stderr
    out = tmp_path / "ray"
    proc = subprocess.Popen([sys.executable, "-m", "app.cli", *ARGS, "--ray", "--out", str(out)], text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    deadline = time.monotonic() + HANG_GUARD_S
    while _rows(out / "eval_runs.sqlite") < 2:
        assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
        time.sleep(0.5)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=HANG_GUARD_S)
    assert proc.returncode == 128 + signal.SIGTERM, err
    kept = _rows(out / "eval_runs.sqlite")
    assert 2 <= kept < 6, "the stop came too late to test a resume"
    resumed = subprocess.run([sys.executable, "-m", "app.cli", *ARGS, "--ray", "--resume", "--out", str(out)],
                             capture_output=True, text=True, timeout=HANG_GUARD_S)
    assert resumed.returncode == 0, resumed.stderr
    assert f"resume: {kept} of 6" in resumed.stderr
    assert _poses(out) == _poses(tmp_path / "local")
