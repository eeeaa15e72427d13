"""A 200-run campaign on a local Ray cluster: a worker killed halfway loses no finished row, the campaign stopped
halfway resumes and completes, and every row matches the local pool's for the same seeds."""

from __future__ import annotations

import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.conftest import HANG_GUARD_S

SHORT_PICK = """# the default pick cut at 1 s of sim time: a run costs about a second, so 200 of them take minutes
name: short-pick
max_sim_time_s: 1.0
settle_after_s: 0.0
cell: {gripper: origami3, object: test-flat-20}
"""


def _campaign_file(tmp_path: Path, seeds: int) -> Path:
    (tmp_path / "short.yaml").write_text(SHORT_PICK)
    path = tmp_path / f"campaign{seeds}.yaml"
    path.write_text(f"name: short{seeds}\nscenario: {tmp_path / 'short.yaml'}\nseeds: {seeds}\n")
    return path


def _rows(db: Path) -> dict[str, tuple]:
    if not db.exists():
        return {}
    with sqlite3.connect(db, timeout=60) as con:
        return {k: (s, f) for k, s, f in con.execute("SELECT key, status, figures FROM runs")}


def _figures(rows: dict[str, tuple]) -> dict[str, str]:
    import json

    timing = {"wall_time_s", "real_time_factor", "plan_s"}
    return {k: json.dumps({x: v for x, v in json.loads(f).items() if x not in timing}, sort_keys=True)
            for k, (_, f) in rows.items()}


def _gripcell(*args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "app.cli", "campaign", *args], text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)


def _wait_rows(db: Path, n: int, proc: subprocess.Popen) -> None:
    deadline = time.monotonic() + HANG_GUARD_S
    while len(_rows(db)) < n:
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline
        time.sleep(0.5)


def _ray_workers() -> list[int]:
    out = subprocess.run(["ps", "-eo", "pid,args"], capture_output=True, text=True).stdout
    return [int(line.split()[0]) for line in out.splitlines() if "ray::timed" in line]


@pytest.mark.slow  # about five minutes on 2 cores; CI's slow step runs it
def test_a_200_run_ray_campaign_survives_a_killed_worker_and_a_stop_and_matches_the_local_pool(tmp_path: Path) -> None:
    spec, out = _campaign_file(tmp_path, 200), tmp_path / "ray"
    db = out / "results.sqlite"
    proc = _gripcell(str(spec), "--ray", "--workers", "2", "--out", str(out))
    _wait_rows(db, 40, proc)
    before_kill = _rows(db)
    workers = _ray_workers()
    assert workers, "no Ray worker process found"
    subprocess.run(["kill", "-9", str(workers[0])], check=True)  # a worker dies in the middle of a run
    _wait_rows(db, len(before_kill) + 40, proc)
    proc.send_signal(signal.SIGTERM)  # then the whole campaign is stopped
    _, err = proc.communicate(timeout=HANG_GUARD_S)
    assert proc.returncode == 128 + signal.SIGTERM and "Traceback" not in err, err
    stopped = _rows(db)
    assert set(before_kill) <= set(stopped) and _figures(before_kill) == _figures({k: stopped[k] for k in before_kill})
    assert all(status == "done" for status, _ in stopped.values()), "the killed worker's run was not tried again"
    assert 80 <= len(stopped) < 200
    resumed = _gripcell(str(spec), "--ray", "--workers", "2", "--out", str(out), "--resume")
    _, err = resumed.communicate(timeout=HANG_GUARD_S)
    assert resumed.returncode == 0, err
    assert f"resume: {len(stopped)} of 200" in err
    final = _rows(db)
    assert len(final) == 200 and _figures({k: final[k] for k in stopped}) == _figures(stopped)
    local_out = tmp_path / "local"
    local = _gripcell(str(_campaign_file(tmp_path, 20)), "--workers", "2", "--out", str(local_out))
    _, err = local.communicate(timeout=HANG_GUARD_S)
    assert local.returncode == 0, err
    local_rows = _figures(_rows(local_out / "results.sqlite"))  # seeds 0 to 19: the same runs, the same keys
    assert len(local_rows) == 20 and local_rows == {k: _figures(final)[k] for k in local_rows}
    assert (out / "campaign.md").exists() and (out / "campaign.png").exists()
