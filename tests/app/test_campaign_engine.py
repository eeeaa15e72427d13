"""The one engine: a dead worker costs only its own job (tried once more), results land in SQLite as each job
ends, a resumed batch runs only what is missing, and the local pool and Ray give the same results."""

from __future__ import annotations

import os
import time
from pathlib import Path

import pytest

from app.campaign.engine import LocalEngine, RayEngine, run_jobs
from app.campaign.store import ResultStore


def square(job: tuple[int, str]) -> dict:
    """A job for the engine's tests: n squared; 'die' kills its worker process outright, 'raise' raises."""
    n, how = job
    if how == "die":
        os._exit(9)  # as a segfault or the OOM killer would: no exception, no cleanup
    if how == "die-once" and not Path(f"{os.environ['ENGINE_TEST_DIR']}/died-{n}").exists():
        time.sleep(0.3)  # a 'die' beside it usually breaks the pool first: this job's first try is then collateral
        Path(f"{os.environ['ENGINE_TEST_DIR']}/died-{n}").touch()
        os._exit(9)
    if how == "raise":
        raise ValueError(f"job {n} is bad")
    return {"n": n, "square": n * n}


def _describe(r: dict) -> str:
    return f"{r['n']}^2 = {r['square']}"


def test_a_dead_worker_costs_only_its_job_which_is_tried_once_more(tmp_path: Path,
                                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("ENGINE_TEST_DIR", str(tmp_path))
    jobs = [(n, "ok") for n in range(6)] + [(6, "die-once"), (7, "die"), (8, "raise")]
    lines: list[str] = []
    batch = run_jobs(square, jobs, LocalEngine(2), _describe, lines.append)
    assert [r["square"] if r else None for r in batch.results] == [0, 1, 4, 9, 16, 25, 36, None, None]
    assert set(batch.errors) == {7, 8}
    assert "worker process died" in batch.errors[7] and "the last 2 alone" in batch.errors[7]
    assert "ValueError: job 8 is bad" in batch.errors[8]
    assert len(lines) == len(jobs) and "left" in lines[-1] and "to go" in lines[-1]  # progress per job


def test_results_are_kept_as_each_job_ends_and_resume_runs_only_what_is_missing(tmp_path: Path) -> None:
    store = ResultStore(tmp_path / "runs.sqlite")
    first = run_jobs(square, [(n, "ok") for n in range(4)], LocalEngine(2), _describe, lambda s: None, store=store)
    assert [r["square"] for r in first.results] == [0, 1, 4, 9]
    kept = ResultStore(tmp_path / "runs.sqlite").finished()  # a second reader sees every row committed
    assert len(kept) == 4 and all(r.status == "done" and r.attempts == 1 for r in kept.values())
    said: list[str] = []
    again = run_jobs(square, [(n, "ok") for n in range(6)], LocalEngine(2), _describe, said.append, store=store)
    assert [r["square"] for r in again.results] == [0, 1, 4, 9, 16, 25]
    assert said[0].startswith("resume: 4 of 6") and len(said) == 3  # the resume line, then only the 2 new jobs
    assert ResultStore(tmp_path / "runs.sqlite").finished()[repr((5, "ok"))].figures == {"n": 5, "square": 25}


def test_a_reader_never_finds_the_results_file_without_its_table(tmp_path: Path,
                                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    """sqlite makes an empty database as it connects: a reader polling for rows (a report, a test) found the file
    and no table in it. Every connection to the results file now finds the table already there."""
    import sqlite3

    import app.campaign.store as store_module

    path = tmp_path / "runs.sqlite"
    connect, seen = sqlite3.connect, []

    def checked(where: object, *args: object, **kwargs: object) -> sqlite3.Connection:
        if Path(where) == path:
            with connect(f"file:{path}?mode=ro", uri=True) as raw:  # raises where there is no file at all
                seen.append(raw.execute("SELECT name FROM sqlite_master WHERE name = 'runs'").fetchall())
        return connect(where, *args, **kwargs)

    monkeypatch.setattr(store_module.sqlite3, "connect", checked)
    store = ResultStore(path)
    store.record("k", ("job",), "done", 1, None, {"n": 1}, 0.1)
    assert seen == [[("runs",)]] and ResultStore(path).finished()["k"].figures == {"n": 1}
    assert not (tmp_path / "runs.sqlite.new").exists()


@pytest.mark.slow  # starts a local Ray cluster (about 10 s); CI's slow step runs it
def test_ray_gives_the_local_pools_results_and_survives_a_dead_worker(tmp_path: Path,
                                                                      monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("ENGINE_TEST_DIR", str(tmp_path))
    jobs = [(n, "ok") for n in range(8)] + [(8, "die-once"), (9, "raise")]
    local = run_jobs(square, jobs, LocalEngine(2), _describe, lambda s: None)
    for marker in tmp_path.glob("died-*"):
        marker.unlink()
    ray = run_jobs(square, jobs, RayEngine(2), _describe, lambda s: None)
    assert ray.results == local.results and set(ray.errors) == set(local.errors) == {9}
