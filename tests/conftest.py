"""Shared fixtures: one default-scenario run, recorded, reused by the tests that read it."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

os.environ.setdefault("RERUN_ANALYTICS", "false")

from app.run.loop import RunResult, run_scenario  # noqa: E402
from app.run.scenario import DEFAULT_SCENARIO, load_scenario  # noqa: E402

# A guard against a hung process, never a speed check: a run that takes seconds here quiet may take many times
# longer beside a second copy of the suite, and must still pass.
HANG_GUARD_S = 1800

ARTIFACTS = Path(__file__).resolve().parent.parent / "test-artifacts"


@pytest.fixture(scope="session")
def default_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[RunResult, Path]:
    """The default pick-and-place scenario, run once with recording on."""
    path = tmp_path_factory.mktemp("rec") / "default.rrd"
    scenario = load_scenario(DEFAULT_SCENARIO)
    return run_scenario(scenario, DEFAULT_SCENARIO.read_text(), path), path


@pytest.fixture(scope="session")
def artifacts() -> Path:
    ARTIFACTS.mkdir(exist_ok=True)
    return ARTIFACTS
