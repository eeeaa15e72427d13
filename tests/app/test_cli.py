"""Bad input gets one clear line and exit 2, never a traceback."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from app.run.scenario import ScenarioError, load_scenario
from tests.conftest import HANG_GUARD_S


def gripcell(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "app.cli", *args], capture_output=True, text=True, cwd=cwd,
                          timeout=HANG_GUARD_S)


def _one_line_exit_2(proc: subprocess.CompletedProcess, needle: str) -> None:
    assert proc.returncode == 2, proc.stderr
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, proc.stderr
    assert "Traceback" not in proc.stderr and needle in lines[0]


def test_bad_scenario_field(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("cell:\n  seed: many\n")
    _one_line_exit_2(gripcell("run", str(bad)), "cell.seed")


def test_unknown_scenario_field_names_file_and_field(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("[grasp]\ntarget_force = 2.0\n")
    with pytest.raises(ScenarioError, match=r"bad.toml: unknown field 'grasp.target_force'"):
        load_scenario(bad)


def test_malformed_yaml(tmp_path: Path) -> None:
    bad = tmp_path / "broken.yaml"
    bad.write_text("cell: [unclosed\n")
    _one_line_exit_2(gripcell("run", str(bad)), "not valid YAML")


def test_unknown_object() -> None:
    _one_line_exit_2(gripcell("run", "--object", "teapot-of-doom"), "unknown object")


def test_unwritable_record_path() -> None:
    _one_line_exit_2(gripcell("run", "--record", "/proc/nowhere/run.rrd"), "cannot write recording")


def test_inspect_missing_and_corrupt(tmp_path: Path) -> None:
    _one_line_exit_2(gripcell("inspect", str(tmp_path / "none.rrd")), "no such recording")
    corrupt = tmp_path / "corrupt.rrd"
    corrupt.write_bytes(b"RRF2" + b"\x00garbage" * 50)
    _one_line_exit_2(gripcell("inspect", str(corrupt)), "not a readable Rerun recording")


def test_toml_scenario_runs_like_yaml(tmp_path: Path) -> None:
    scenario = tmp_path / "s.toml"
    scenario.write_text('name = "toml-run"\n[cell]\nobject = "test-flat-10"\n[grasp]\ntarget_force_n = 2.5\n')
    loaded = load_scenario(scenario)
    assert loaded.name == "toml-run" and loaded.cell.object == "test-flat-10" and loaded.grasp.target_force_n == 2.5
