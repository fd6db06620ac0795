"""The local engine: a pool of worker processes on this machine, each warming its models once.

``concurrent.futures.ProcessPoolExecutor`` with fresh (spawned) processes: a fork of a driver that
has loaded numba, OpenCV and LiteRT is not safe. When a worker dies (killed, out of memory) the pool
is broken and every job in it fails with ``BrokenProcessPool``; the engine then starts a new pool, and
the scheduler sends those jobs again (they count as a lost worker: retried up to ``--retries``).
"""

from __future__ import annotations

import functools
import multiprocessing
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool

from imagetalk.batch.work import Outcome, Task, run_task, warm_up

__all__ = ["LocalEngine", "LostWorker"]


class LostWorker(Exception):
    """The process running a job died before it answered: the job may be retried."""


class LocalEngine:
    """Run tasks on ``workers`` local processes.

    Parameters
    ----------
    workers : int
        How many processes (one job each at a time).
    speak : bool
        Warm the voice and the renderer too (not for a dry run).
    """

    name = "local"

    def __init__(self, workers: int, speak: bool = True) -> None:
        self.workers = workers
        self._warm_up = functools.partial(warm_up, speak=speak)
        self._pool = self._start()
        self._pools: dict[Future, ProcessPoolExecutor] = {}  # which pool each task went to

    def _start(self) -> ProcessPoolExecutor:
        spawn = multiprocessing.get_context("spawn")
        return ProcessPoolExecutor(self.workers, mp_context=spawn, initializer=self._warm_up)

    @property
    def capacity(self) -> int:
        """How many jobs to keep sent: two per worker, so none waits for the driver between jobs."""
        return 2 * self.workers

    def submit(self, task: Task) -> Future:
        """Send one task; a broken pool is replaced first."""
        try:
            future = self._pool.submit(run_task, task)
        except BrokenProcessPool:
            self._pool = self._start()
            future = self._pool.submit(run_task, task)
        self._pools[future] = self._pool
        return future

    def wait(self, handles: list[Future]) -> list[tuple[Future, Outcome | LostWorker]]:
        """Block until one or more tasks end; each one's :class:`Outcome`, or :class:`LostWorker`."""
        done, _ = wait(handles, return_when=FIRST_COMPLETED)
        results: list[tuple[Future, Outcome | LostWorker]] = []
        broken = False
        for future in done:
            pool = self._pools.pop(future, None)
            try:
                results.append((future, future.result()))
            except BrokenProcessPool:
                results.append((future, LostWorker("BrokenProcessPool")))
                broken = broken or pool is self._pool  # the other tasks of an old pool fail too: one restart
        if broken:  # its processes are gone or being ended by the pool: joining them is quick
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = self._start()
        return results

    def close(self, cancel: bool = False) -> None:
        """Stop the workers; ``cancel`` drops the tasks not yet started (and kills the pool's processes)."""
        if cancel:
            processes = list((getattr(self._pool, "_processes", None) or {}).values())
            self._pool.shutdown(wait=False, cancel_futures=True)
            for process in processes:  # --fail-fast, Ctrl-C: the jobs under way stop now
                process.terminate()
            for process in processes:  # gone before the scheduler removes their temporary parts
                process.join(10)
        else:
            self._pool.shutdown(wait=True)
