"""One engine for every batch of runs: a local process pool, or a Ray cluster, behind the same call.

    jobs -> Engine.run(fn, jobs, on_done) -> on_done(Done) as each job ends, in the parent -> the caller's store

`LocalEngine` runs spawned processes (a worker that dies is replaced, and the jobs it was running are tried
once more); `RayEngine` sends the same function to a Ray cluster (a local one started here when no address is
given; Ray retries a task whose worker died once). Labelling, calibration, evaluation, the benches, data
collection and campaigns all go through `run_jobs`, which adds resume (an optional `ResultStore`), progress lines
and the results in the jobs' order.
"""

from __future__ import annotations

import multiprocessing as mp
import signal
import sys
import time
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from typing import Any, Protocol

from app.campaign.store import ResultStore
from app.errors import Interrupted

MAX_ATTEMPTS = 2  # a run whose worker dies (alone) is tried once more, then recorded as failed


@dataclass(frozen=True)
class Done:
    """One job's end, as the engine reports it."""

    index: int  # into the jobs list
    result: Any  # the function's return value; None when it failed
    error: str | None  # why it failed: the exception, or the worker's death
    attempts: int
    wall_s: float  # the job's own wall time on its worker (s)


@dataclass(frozen=True)
class Batch:
    """What a batch of jobs gave: each job's result in the jobs' order (None where it failed), and the reasons."""

    results: list[Any]
    errors: dict[int, str]  # job index -> why it failed

    def raise_failures(self, jobs: list, what: str = "jobs") -> None:
        """RuntimeError naming how many failed and the first of them (with its job), if any did."""
        if self.errors:
            first = min(self.errors)
            raise RuntimeError(f"{len(self.errors)} of {len(jobs)} {what} failed to run; the first, "
                               f"{jobs[first]!r:.120}: {self.errors[first]}")


class Engine(Protocol):
    name: str
    workers: int

    def run(self, fn: Callable[[Any], Any], jobs: list, on_done: Callable[[Done], None]) -> None: ...


def quiet_worker() -> None:
    """A worker's initializer: a Ctrl-C (sent to the whole process group) and a SIGTERM are the parent's to
    answer; it stops the pool, and the workers end without a traceback each."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def timed(fn: Callable[[Any], Any], job: Any) -> tuple[Any, float]:
    """fn(job) and its wall time (s): what a worker runs."""
    start = time.perf_counter()
    return fn(job), time.perf_counter() - start


def _why(err: BaseException) -> str:
    return f"{type(err).__name__}: {str(err).strip().splitlines()[0][:300] if str(err).strip() else ''}".rstrip(": ")


class LocalEngine:
    """Spawned worker processes on this machine."""

    name = "local"

    def __init__(self, workers: int) -> None:
        self.workers = workers

    def run(self, fn: Callable[[Any], Any], jobs: list, on_done: Callable[[Done], None]) -> None:
        """All jobs on `workers` processes. When a worker dies, the jobs that were in flight are run again one at a
        time, so that a death names the job that causes it: a job that dies alone is tried once more alone and,
        dying again, failed; the others go on. A job killed only beside another's death is not counted against
        it (which of two jobs in flight got the pool's break first is a race)."""
        todo, attempts = list(range(len(jobs))), [0] * len(jobs)
        while todo:
            lost, todo = self._until_broken(fn, jobs, todo, self.workers, attempts, on_done)
            for i in lost:  # the suspects, each alone
                if all(self._until_broken(fn, jobs, [i], 1, attempts, on_done)[0] for _ in range(MAX_ATTEMPTS)):
                    on_done(Done(i, None, f"its worker process died ({attempts[i]} tries, the last "
                                          f"{MAX_ATTEMPTS} alone)", attempts[i], 0.0))

    def _until_broken(self, fn: Callable, jobs: list, todo: list[int], width: int, attempts: list[int],
                      on_done: Callable[[Done], None]) -> tuple[list[int], list[int]]:
        """Run `todo`, `width` at a time, on one pool until they are done or a worker dies: the jobs that were in
        flight when it died, and those not started."""
        queue, running = list(todo), {}  # type: ignore[var-annotated]
        pool = ProcessPoolExecutor(width, mp_context=mp.get_context("spawn"), initializer=quiet_worker)
        try:
            while queue or running:
                while queue and len(running) < width:
                    i = queue.pop(0)
                    attempts[i] += 1
                    running[pool.submit(timed, fn, jobs[i])] = i
                finished, _ = wait(running, return_when=FIRST_COMPLETED)
                broken = self._collect(finished, running, on_done, attempts)
                if broken:
                    pool.shutdown(wait=False, cancel_futures=True)
                    return broken + list(running.values()), queue
        except BaseException:  # interrupted: stop the runs in flight now rather than wait for them to end
            for process in list((getattr(pool, "_processes", None) or {}).values()):
                process.terminate()
            pool.shutdown(wait=False, cancel_futures=True)
            raise
        pool.shutdown()
        return [], []

    @staticmethod
    def _collect(finished: set[Future], running: dict, on_done: Callable[[Done], None], attempts: list[int]) -> list[int]:
        broken = []
        for future in finished:
            i = running.pop(future)
            err = future.exception()
            if isinstance(err, BrokenProcessPool):
                broken.append(i)
            elif err is not None:
                on_done(Done(i, None, _why(err), attempts[i], 0.0))
            else:
                result, wall_s = future.result()
                on_done(Done(i, result, None, attempts[i], wall_s))
        return broken


class RayEngine:
    """A Ray cluster: the one at `address`, or a local one with `workers` CPUs started (and stopped) here."""

    name = "ray"

    def __init__(self, workers: int, address: str | None = None) -> None:
        self.workers, self.address = workers, address

    def run(self, fn: Callable[[Any], Any], jobs: list, on_done: Callable[[Done], None]) -> None:
        try:
            import ray
        except ImportError:
            raise RuntimeError("Ray is not installed: pip install -e '.[ray]'") from None
        started = not ray.is_initialized()
        if started:
            local = {"num_cpus": self.workers} if self.address is None else {}
            handlers = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
            ray.init(address=self.address, include_dashboard=False, log_to_driver=False, logging_level="ERROR",
                     configure_logging=True, **local)
            for s, handler in handlers.items():  # ray.init installs its own: SIGINT/SIGTERM stay the command's
                signal.signal(s, handler)
        stop: list[int] = []  # a signal seen while Ray waits: raised from Python, never inside Ray's own C code
        handlers = {s: signal.signal(s, lambda signum, frame: stop.append(signum)) for s in (signal.SIGINT, signal.SIGTERM)}
        try:
            self._run(ray, fn, jobs, on_done, stop)
        finally:
            for s, handler in handlers.items():
                signal.signal(s, handler)
            if started:
                ray.shutdown()

    def _run(self, ray: Any, fn: Callable, jobs: list, on_done: Callable[[Done], None], stop: list[int]) -> None:
        task = ray.remote(num_cpus=1, max_retries=MAX_ATTEMPTS - 1, retry_exceptions=False)(timed)
        slots = max(1, int(ray.cluster_resources().get("CPU", self.workers)))
        queue, running = list(range(len(jobs))), {}
        while queue or running:
            while queue and len(running) < slots:
                i = queue.pop(0)
                running[task.remote(fn, jobs[i])] = i
            ready, _ = ray.wait(list(running), num_returns=1, timeout=0.2)
            if stop:
                raise Interrupted(stop[0])
            if not ready:
                continue
            i = running.pop(ready[0])
            try:
                result, wall_s = ray.get(ready[0])
                on_done(Done(i, result, None, 1, wall_s))
            except (ray.exceptions.WorkerCrashedError, ray.exceptions.NodeDiedError) as err:
                on_done(Done(i, None, f"its worker process died {MAX_ATTEMPTS} times ({_why(err)})", MAX_ATTEMPTS, 0.0))
            except ray.exceptions.RayTaskError as err:
                on_done(Done(i, None, _why(err.cause if err.cause is not None else err), 1, 0.0))


def as_engine(workers: int | Engine) -> Engine:
    """An engine as given, or a local pool of that many workers."""
    return LocalEngine(workers) if isinstance(workers, int) else workers


def make_engine(workers: int, ray_address: str | None = None, use_ray: bool = False) -> Engine:
    """The local pool, or Ray (at `ray_address`, or a local cluster when it is None)."""
    return RayEngine(workers, ray_address) if use_ray else LocalEngine(workers)


def run_jobs(fn: Callable[[Any], Any], jobs: list, engine: Engine, describe: Callable[[Any], str],
             log: Callable[[str], None] = lambda s: print(s, file=sys.stderr), store: ResultStore | None = None,
             key: Callable[[Any], str] = repr) -> Batch:
    """fn over jobs on the engine, the results in the jobs' order (None for a failed job, with its reason in
    `errors`). With a store, a job whose key is already there is not run again, and each finished job is recorded
    there as it ends. A progress line per job: done, failed and left, and the time to go."""
    results: list[Any] = [None] * len(jobs)
    errors: dict[int, str] = {}
    kept = store.finished() if store is not None else {}
    todo = []
    for i, job in enumerate(jobs):
        if key(job) in kept:
            results[i] = kept[key(job)].result
            if kept[key(job)].status != "done":
                errors[i] = kept[key(job)].reason or "failed"
        else:
            todo.append(i)
    if kept and todo != list(range(len(jobs))):
        log(f"resume: {len(jobs) - len(todo)} of {len(jobs)} runs already in {store.path}")
    counts, start = {"done": 0, "failed": 0}, time.perf_counter()

    def on_done(d: Done) -> None:
        i = todo[d.index]
        results[i] = d.result
        if d.error is not None:
            errors[i] = d.error
        counts["done" if d.error is None else "failed"] += 1
        if store is not None:
            store.record(key(jobs[i]), jobs[i], "done" if d.error is None else "failed", d.attempts, d.error,
                         d.result, d.wall_s)
        n, elapsed = counts["done"] + counts["failed"], time.perf_counter() - start
        what = describe(d.result) if d.error is None else f"{key(jobs[i])[:80]} FAILED: {d.error}"
        log(f"[{n}/{len(todo)}] {what} ({counts['failed']} failed, {len(todo) - n} left, {elapsed:.0f} s, "
            f"~{elapsed / n * (len(todo) - n):.0f} s to go)")

    if todo:
        engine.run(fn, [jobs[i] for i in todo], on_done)
    return Batch(results, errors)


def run_pool(fn: Callable[[Any], Any], jobs: list, workers: int | Engine, describe: Callable[[Any], str],
             log: Callable[[str], None] = lambda s: print(s, file=sys.stderr)) -> list:
    """fn over jobs on `workers` local processes (or on the engine given), a progress line per job, the results in
    the jobs' order. A job that raised is an error here, as it was before engines: the caller has no row for it."""
    batch = run_jobs(fn, jobs, as_engine(workers), describe, log)
    batch.raise_failures(jobs)
    return batch.results
