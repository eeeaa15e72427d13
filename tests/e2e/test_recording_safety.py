"""A recording survives SIGINT and SIGTERM, and two runs on one path cannot destroy each other.

The runs are real `gripcell run` processes; each signal is sent at a moment defined by what the run has done
(before anything is written, once the recording has started), never after a fixed number of seconds.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from app.run.inspect_rrd import RecordingError, read_recording
from tests.conftest import HANG_GUARD_S


def _start(*args: str, cwd: Path) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "app.cli", "run", *args], cwd=cwd, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)


def _wait_for(condition, proc: subprocess.Popen) -> None:  # noqa: ANN001
    deadline = time.monotonic() + HANG_GUARD_S
    while not condition():
        assert proc.poll() is None, f"the run ended first: {proc.communicate()}"
        assert time.monotonic() < deadline, "the run never got there"
        time.sleep(0.05)


def _ticks_logged(partial: Path) -> bool:
    """Whether the recording being written already holds a true-force sample past sim time 0."""
    # Its size alone was no sign of ticks: on a loaded machine 200 kB of scene and plan were written before the
    # first tick, and a signal then left a recording with nothing of the loop in it.
    if not partial.exists() or partial.stat().st_size < 200_000:
        return False
    try:
        return any(t is not None and t > 0 for t, _ in read_recording(partial).get("force/true", []))
    except RecordingError:  # its first chunk still being written
        return False


def _verifies(path: Path) -> bool:
    proc = subprocess.run(["rerun", "rrd", "verify", str(path)], capture_output=True, text=True, timeout=HANG_GUARD_S)
    return proc.returncode == 0


def _inspect(path: Path) -> dict:
    proc = subprocess.run([sys.executable, "-m", "app.cli", "inspect", str(path), "--json"], capture_output=True,
                          text=True, timeout=HANG_GUARD_S)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


def _short_clean_stop(proc: subprocess.Popen, sig: signal.Signals) -> str:
    _, err = proc.communicate(timeout=HANG_GUARD_S)
    assert proc.returncode == 128 + sig, err
    assert "Traceback" not in err and f"stopped by {sig.name}" in err, err
    assert len([line for line in err.splitlines() if line.strip()]) <= 3, err
    return err


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT], ids=["TERM", "INT"])
def test_a_signal_mid_run_leaves_a_recording_that_verifies_and_says_unfinished(tmp_path: Path, sig: signal.Signals) -> None:
    target = tmp_path / "run.rrd"
    partial = tmp_path / ".run.rrd.partial"
    proc = _start("--record", str(target), cwd=tmp_path)
    _wait_for(lambda: _ticks_logged(partial), proc)
    proc.send_signal(sig)
    _short_clean_stop(proc, sig)
    assert target.is_file() and not partial.exists()
    assert _verifies(target)
    summary = _inspect(target)
    assert summary["finished"] is False and summary["outcome"] == "unfinished", summary
    assert summary["sim_time_s"] > 0 and "force/true" in summary["entities"]


def test_a_signal_before_the_recording_starts_leaves_no_file(tmp_path: Path) -> None:
    target = tmp_path / "early.rrd"
    proc = _start("--record", str(target), cwd=tmp_path)
    proc.send_signal(signal.SIGTERM)  # at once: the process is still loading its libraries
    _, err = proc.communicate(timeout=HANG_GUARD_S)
    if proc.returncode != -signal.SIGTERM:  # killed before the interpreter ran a line of gripcell: nothing to say
        assert proc.returncode == 128 + signal.SIGTERM and "stopped by SIGTERM" in err and "Traceback" not in err, err
    assert not target.exists() or _verifies(target)
    assert not [p for p in tmp_path.iterdir() if p.stat().st_size == 0], list(tmp_path.iterdir())


@pytest.mark.slow  # CI's slow step runs it (the default run stays under 6 minutes)
def test_two_runs_on_one_path_the_second_is_refused_and_the_first_keeps_its_recording(tmp_path: Path) -> None:
    target = tmp_path / "shared.rrd"
    partial = tmp_path / ".shared.rrd.partial"
    first = _start("--record", str(target), cwd=tmp_path)
    _wait_for(lambda: partial.exists() and partial.stat().st_size > 0, first)
    second = subprocess.run([sys.executable, "-m", "app.cli", "run", "--record", str(target)], cwd=tmp_path,
                            capture_output=True, text=True, timeout=HANG_GUARD_S)
    assert second.returncode == 2 and "another run is writing" in second.stderr, second.stderr
    out, err = first.communicate(timeout=HANG_GUARD_S)
    assert first.returncode in (0, 1), err  # the grasp's own outcome
    assert _verifies(target) and _inspect(target)["finished"] is True
    third = subprocess.run([sys.executable, "-m", "app.cli", "run", "--record", str(target)], cwd=tmp_path,
                           capture_output=True, text=True, timeout=HANG_GUARD_S)
    assert third.returncode == 2 and "exists" in third.stderr and "--force" in third.stderr, third.stderr
    assert _verifies(target), "the refused run touched the first one's recording"
