"""The one executor of every experiment grid of ``train/``: jobs in this process, a process pool, or Ray.

``ca-validate``, ``ca-bench laws`` (the leaderboard), ``ca-envelope``, ``ca-search`` and ``ca-compare``'s
trainings and evaluations hand their cells to :func:`run_jobs` (results in job order) or :func:`iter_jobs`
(results as each finishes); ``on_result`` lets a command save after every cell:

    results = run_jobs(run_cell, cells, workers=2, progress=True, desc="ca-envelope")

One signal handling for all of them:

- workers ignore SIGINT (a Ctrl-C at the terminal reaches the whole process group; the parent decides) and
  die on SIGTERM unless the job installs its own handler (a training saves its checkpoint, then stops);
- in the parent, a ``KeyboardInterrupt`` (Ctrl-C, or the :class:`train.cli.Interrupted` a
  :class:`train.cli.SignalGuard` raises for SIGINT or SIGTERM) cancels the queued jobs, sends SIGTERM to every
  worker until all have stopped, and is raised again, so that the command prints its one line and exits
  128 + the signal's number; any other exception stops the workers the same way;
- a job that returns a result saying it was interrupted (``interrupted(result)`` gives its signal number)
  stops the run the same way, as that signal.

The process pool forks (``multiprocessing`` "fork" context), as the commands did before: a job function and
its arguments need not be picklable into a fresh interpreter, only the results must pickle back.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import sys
import time
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from typing import Any, Callable, Iterator, Sequence

from train import cli

#: Seconds between the SIGTERMs sent to workers that have not stopped yet.
STOP_POLL_S = 0.5


def worker_signals() -> None:
    """A worker's signal handlers: SIGINT ignored (the parent stops the workers), SIGTERM the default (die)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def connect_ray(address: str, purpose: str = "--ray"):
    """``ray``, initialised: joined to the cluster at ``address`` (``auto``: the running one) or, for
    ``local``, a Ray instance started here; a session already initialised in this process is used as it is.
    ``purpose`` (e.g. ``"ca-compare --ray"``) names what needs Ray in the message when it is not installed.

    Raises:
        ModuleNotFoundError: Ray is not installed (the message names the extra).
        ConnectionError: no cluster at ``address``.
    """
    from train.rllib import require_ray

    ray = require_ray(purpose)
    if not ray.is_initialized():
        if address == "local":
            ray.init(include_dashboard=False, log_to_driver=False, configure_logging=False)
        else:
            ray.init(address=address, log_to_driver=False, configure_logging=False)
    return ray


def check_workers(workers: Any, flag: str = "--jobs") -> int:
    """``workers`` as an int >= 1, or ``ValueError`` naming ``flag``."""
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"argument {flag}: must be an integer >= 1, got {workers!r}")
    return workers


class _Held:
    """SIGINT and SIGTERM ignored inside ``with``, the previous handlers back after (main thread only)."""

    def __enter__(self) -> "_Held":
        self.previous = {}
        for s in (signal.SIGINT, signal.SIGTERM):
            try:
                self.previous[s] = signal.signal(s, signal.SIG_IGN)
            except ValueError:  # not the main thread: Python cannot set handlers there
                pass
        return self

    def __exit__(self, *exc) -> None:
        for s, old in self.previous.items():
            signal.signal(s, old)


def stop_pool(pool: ProcessPoolExecutor) -> None:
    """Cancel the queued jobs and SIGTERM the pool's workers until all have stopped.

    A worker saving a checkpoint holds the signal until its save is done; a job already handed to a worker is
    stopped the same way, not run to the end. Further SIGINT and SIGTERM are ignored meanwhile (the run is
    stopping already).
    """
    with _Held():
        processes = list((getattr(pool, "_processes", None) or {}).values())
        pool.shutdown(wait=False, cancel_futures=True)
        while True:
            alive = [process for process in processes if process.is_alive()]
            if not alive:
                break
            for process in alive:
                try:
                    os.kill(process.pid, signal.SIGTERM)
                except OSError:
                    pass
            time.sleep(STOP_POLL_S)
        for process in processes:
            process.join(timeout=0)


def _check_result(result: Any, interrupted: Callable[[Any], int | None] | None) -> None:
    if interrupted is not None:
        signum = interrupted(result)
        if signum is not None:
            raise cli.Interrupted(signum)


def _iter_pool(function, jobs, workers, interrupted) -> Iterator[tuple[int, Any]]:
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("fork"),
                               initializer=worker_signals)
    try:
        futures: dict[Future, int] = {pool.submit(function, job): k for k, job in enumerate(jobs)}
        pending = set(futures)
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for future in sorted(done, key=futures.get):
                result = future.result()
                _check_result(result, interrupted)
                yield futures[future], result
    except BaseException:
        stop_pool(pool)
        raise
    pool.shutdown(wait=True)


def _iter_ray(function, jobs, address, interrupted) -> Iterator[tuple[int, Any]]:
    ray = connect_ray(address)
    task = ray.remote(num_cpus=1, max_retries=0)(function)
    refs = [task.remote(job) for job in jobs]
    where = {ref: k for k, ref in enumerate(refs)}
    pending = list(refs)
    try:
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            for ref in done:
                result = ray.get(ref)
                _check_result(result, interrupted)
                yield where[ref], result
    except BaseException:
        with _Held():
            for ref in pending:
                ray.cancel(ref)
        raise


def iter_jobs(function: Callable[[Any], Any], jobs: Sequence[Any], workers: int = 1, progress: bool = False,
              desc: str = "jobs", ray_address: str | None = None, labels: Sequence[str] | None = None,
              interrupted: Callable[[Any], int | None] | None = None) -> Iterator[tuple[int, Any]]:
    """``function(job)`` for every job; yields ``(index, result)`` as each finishes (module docstring).

    Args:
        function: a module-level function of one job (Ray and the pool call it in another process).
        jobs: the jobs, in the order they are started (the longest first, for a pool).
        workers: processes; 1 runs every job here, in order (and so does a single job).
        progress: a progress bar on stderr.
        desc: the bar's label.
        ray_address: run every job as a Ray task (one CPU each) on this cluster (:func:`connect_ray`) instead.
        labels: one per job, shown beside the bar as each finishes.
        interrupted: of a result, the signal number that interrupted its job, or None: such a result stops the
            run as that signal (:class:`train.cli.Interrupted`).

    Raises:
        KeyboardInterrupt: after the workers have stopped, for a signal or an interrupted result.
        ValueError: ``workers`` is not an integer >= 1.
    """
    from tqdm.auto import tqdm

    workers = check_workers(workers, "workers")
    jobs = list(jobs)
    if labels is not None and len(labels) != len(jobs):
        raise ValueError(f"labels: one per job, got {len(labels)} for {len(jobs)} jobs")
    bar = tqdm(total=len(jobs), desc=desc, unit="job", disable=not progress, file=sys.stderr)
    if ray_address is not None:
        finished = _iter_ray(function, jobs, ray_address, interrupted)
    elif workers > 1 and len(jobs) > 1:
        finished = _iter_pool(function, jobs, min(workers, len(jobs)), interrupted)
    else:
        finished = _iter_serial(function, jobs, interrupted)
    try:
        for index, result in finished:
            if labels is not None:
                bar.set_postfix_str(str(labels[index]), refresh=False)
            bar.update()
            yield index, result
    finally:
        finished.close()  # stops the workers when the caller stopped early (an exception, a signal)
        bar.close()


def _iter_serial(function, jobs, interrupted) -> Iterator[tuple[int, Any]]:
    for k, job in enumerate(jobs):
        result = function(job)
        _check_result(result, interrupted)
        yield k, result


def run_jobs(function: Callable[[Any], Any], jobs: Sequence[Any], workers: int = 1, progress: bool = False,
             desc: str = "jobs", ray_address: str | None = None, labels: Sequence[str] | None = None,
             interrupted: Callable[[Any], int | None] | None = None,
             on_result: Callable[[int, Any], None] | None = None) -> list[Any]:
    """``function(job)`` for every job, the results in job order (:func:`iter_jobs` has the other arguments).

    Args:
        on_result: called with ``(index, result)`` as each job finishes (a command saving what it has); an
            exception it raises, a signal included, stops the workers before it propagates.
    """
    jobs = list(jobs)
    results: list[Any] = [None] * len(jobs)
    finished = iter_jobs(function, jobs, workers, progress, desc, ray_address, labels, interrupted)
    try:
        for index, result in finished:
            results[index] = result
            if on_result is not None:
                on_result(index, result)
    finally:
        finished.close()
    return results
