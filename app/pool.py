"""Jobs on spawned worker processes, with a progress line per finished job (labels, evaluations, benchmarks)."""

from __future__ import annotations

import multiprocessing as mp
import signal
import sys
import time


def _indexed(task: tuple) -> tuple[int, object]:  # noqa: ANN001 - (function, index, job)
    fn, i, job = task
    return i, fn(job)


def quiet_worker() -> None:
    """A pool worker's initializer: a Ctrl-C (sent to the whole process group) and a SIGTERM are the parent's to
    answer; it stops the pool, and the workers end without a traceback each."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def run_pool(fn, jobs: list, workers: int, describe, log=lambda s: print(s, file=sys.stderr)) -> list:  # noqa: ANN001
    """fn over jobs on `workers` spawned processes, a progress line per finished job (describe(result)),
    the results in the jobs' order."""
    results: list = [None] * len(jobs)
    start = time.perf_counter()
    with mp.get_context("spawn").Pool(workers, initializer=quiet_worker) as pool:
        for n, (i, r) in enumerate(pool.imap_unordered(_indexed, [(fn, i, j) for i, j in enumerate(jobs)]), 1):
            results[i] = r
            elapsed = time.perf_counter() - start
            log(f"[{n}/{len(jobs)}] {describe(r)} ({elapsed:.0f} s, ~{elapsed / n * (len(jobs) - n):.0f} s left)")
    return results
