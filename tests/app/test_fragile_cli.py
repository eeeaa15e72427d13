"""`gripcell run fragile ...` and `gripcell bench fragile`, from the command line."""

from __future__ import annotations

import json
from pathlib import Path

import pybullet_data
import pytest

from tests.app.test_cli import _one_line_exit_2, gripcell
from tests.conftest import HANG_GUARD_S


@pytest.mark.slow  # CI's slow step runs it (the default run stays under 6 minutes)
def test_any_urdf_made_fragile_runs_and_reports(tmp_path: Path) -> None:
    urdf = Path(pybullet_data.getDataPath()) / "cube_small.urdf"
    proc = gripcell("run", "fragile", "--object", str(urdf), "--break-force", "0.8", "--mass", "0.01",
                    "--force-source", "oracle", "--record", str(tmp_path / "cube.rrd"), "--json")
    result = json.loads(proc.stdout)
    assert result["force_limit_n"] == 0.8 and result["force_source"] == "oracle"
    assert not result["broken"] and result["peak_force_true_n"] < 0.8, result["reason"]
    assert (tmp_path / "cube.rrd").stat().st_size > 0


@pytest.mark.slow  # CI's slow step runs it (the default run stays well under 6 minutes)
def test_bad_fragile_arguments_are_one_line() -> None:
    _one_line_exit_2(gripcell("run", "fragile", "--break-force", "-2"), "--break-force: field 'cell.break_force_n': got -2.0")
    _one_line_exit_2(gripcell("run", "fragile", "--fault", "gremlins"), "unknown fault 'gremlins'")
    _one_line_exit_2(gripcell("run", "fragile", "--force-source", "psychic"), "unknown force source")
    _one_line_exit_2(gripcell("bench", "fragile", "--objects", "unicorn"), "unknown object 'unicorn'")


@pytest.mark.slow  # CI's slow step runs it (the default run stays under 6 minutes)
def test_bench_fragile_json_has_the_sources_table(tmp_path: Path) -> None:
    proc = gripcell("bench", "fragile", "--objects", "wafer,meringue", "--seeds", "1", "--sources", "oracle,open-loop",
                    "--out", str(tmp_path), "--json")
    assert proc.returncode == 0, proc.stderr
    report = json.loads(proc.stdout)
    for name in ("oracle", "open-loop"):
        row = report["sources"][name]
        assert {"success_rate", "breaks", "drops", "overshoot_pct", "runs"} <= set(row)
        assert row["runs"] == 2
        assert report["suites"]["training"][name]["runs"] == report["suites"]["held-out"][name]["runs"] == 1
    assert report["sources"]["oracle"]["breaks"] == 0 and report["world"] == "real"
    assert "[1/4]" in proc.stderr  # progress per run
    assert (tmp_path / "fragile.png").stat().st_size > 0 and "| wafer |" in (tmp_path / "fragile.md").read_text()
    from app.run.inspect_rrd import read_recording

    data = read_recording(tmp_path / "fragile.rrd")  # the same results, viewable in Rerun
    assert {"bench/table", "bench/success_rate", "bench/breaks"} <= set(data)


def test_a_malformed_fragile_suite_file_is_one_line(tmp_path: Path) -> None:
    import os
    import subprocess
    import sys

    bad = tmp_path / "fragile.yaml"
    bad.write_text("objects:\n  - {name: egg, shape: egg}\n")
    proc = subprocess.run([sys.executable, "-m", "app.cli", "run", "fragile"], capture_output=True, text=True,
                          env={**os.environ, "GRIPCELL_FRAGILE_FILE": str(bad)}, timeout=HANG_GUARD_S)
    _one_line_exit_2(proc, "objects[0]: expected the fields")
