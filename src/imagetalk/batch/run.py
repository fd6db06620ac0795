"""The driver: read the jobs, skip the finished ones, keep the engine busy, retry lost workers, report.

The engine (a local pool, :mod:`imagetalk.batch.local`, or Ray actors, :mod:`imagetalk.batch.cluster`)
only runs tasks; what to run, what to skip, what to retry and what to write in ``results.jsonl`` is
decided here, the same for both.
"""

from __future__ import annotations

import json
import os
import sys
import time
from collections import deque
from dataclasses import asdict, dataclass
from pathlib import Path

from imagetalk.batch.jobs import Job, key_path, read_jobs
from imagetalk.batch.local import LocalEngine, LostWorker
from imagetalk.batch.work import Outcome, Task, remove_parts
from imagetalk.errors import OutputError

__all__ = ["Result", "BatchOptions", "run_batch", "RESULTS_NAME"]

#: The report of a run, one JSON object per job, in the out folder.
RESULTS_NAME = "results.jsonl"


@dataclass(frozen=True)
class Result:
    """One line of ``results.jsonl``.

    Attributes
    ----------
    row : int
        The job's row in the jobs file.
    status : str
        ``"ok"`` (made now), ``"skipped"`` (already made, its key matches) or ``"failed"``.
    output : str
        The video, relative to the out folder, as the row names it.
    key : str or None
        The job's key (:func:`imagetalk.batch.jobs.job_key`).
    seconds : float
        The job's time in its worker (0 when it did not run).
    error : str or None
        Why it failed: the line ``imagetalk say`` prints.
    exit_code : int
        The exit code ``imagetalk say`` would give (0 unless failed).
    worker : str
        ``host:pid`` of the worker that ran it (empty when none did).
    attempts : int
        How many times it was sent to a worker (more than one when a worker was lost).
    """

    row: int
    status: str
    output: str
    key: str | None
    seconds: float
    error: str | None
    exit_code: int
    worker: str
    attempts: int


@dataclass(frozen=True)
class BatchOptions:
    """How to run a batch: the command's options."""

    workers: int | None = None
    ray: str | None = None
    retries: int = 2
    force: bool = False
    fail_fast: bool = False
    dry_run: bool = False
    quiet: bool = False


class _Report:
    """``results.jsonl``, the progress bar and the counts, written as each job ends."""

    def __init__(self, out_dir: Path, total: int, options: BatchOptions) -> None:
        from tqdm import tqdm

        self.counts = {"ok": 0, "skipped": 0, "failed": 0}
        self.path = None if options.dry_run else out_dir / RESULTS_NAME
        self._file = None if self.path is None else self.path.open("w", encoding="utf-8")
        self._bar = tqdm(total=total, unit="job", desc="dry run" if options.dry_run else "batch",
                         disable=options.quiet or not sys.stderr.isatty(), file=sys.stderr)

    def add(self, job: Job, result: Result) -> None:
        self.counts[result.status] += 1
        if self._file is not None:
            self._file.write(json.dumps(asdict(result), ensure_ascii=False) + "\n")
            self._file.flush()  # a killed driver still leaves the report of every job done so far
        if result.status == "failed":
            self._bar.write(f"imagetalk: {job.where}: {result.error}", file=sys.stderr)
        self._bar.set_postfix(self.counts, refresh=False)
        self._bar.update(1)

    def close(self) -> None:
        self._bar.close()
        if self._file is not None:
            self._file.close()


def _finished(job: Job, out_dir: Path) -> bool:
    """The video is there and its key is this job's: made by an earlier run with the same inputs."""
    output = out_dir / job.output
    try:
        return output.is_file() and key_path(output).read_text(encoding="ascii").strip() == job.key
    except OSError:
        return False


def _engine(options: BatchOptions, out_dir: Path, tasks: int):
    if options.ray is not None:
        from imagetalk.batch.cluster import RayEngine

        return RayEngine(options.ray, options.workers, out_dir, speak=not options.dry_run)
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    # No idle processes for a short batch.
    return LocalEngine(max(1, min(options.workers or cores, tasks)), speak=not options.dry_run)


def _result(job: Job, outcome: Outcome, attempts: int) -> Result:
    status = "ok" if outcome.ok else "failed"
    return Result(job.row, status, job.output, job.key, round(outcome.seconds, 3), outcome.error,
                  outcome.exit_code, outcome.worker, attempts)


def _lost(job: Job, attempts: int, why: LostWorker) -> Result:
    message = (f"its worker was lost {attempts} times ({why}: killed, or out of memory); see the worker's log, or "
               "give more --retries")
    return Result(job.row, "failed", job.output, job.key, 0.0, message, 1, "", attempts)


def _schedule(engine, tasks: list[tuple[Job, Task]], report: _Report, options: BatchOptions) -> bool:
    """Keep ``engine.capacity`` tasks in flight until all have ended; True if stopped by ``--fail-fast``."""
    waiting = deque((job, task, 1) for job, task in tasks)
    in_flight: dict[object, tuple[Job, Task, int]] = {}
    stopped = False
    try:
        while in_flight or (waiting and not stopped):
            while waiting and not stopped and len(in_flight) < engine.capacity:
                job, task, attempt = waiting.popleft()
                in_flight[engine.submit(task)] = job, task, attempt
            for handle, answer in engine.wait(list(in_flight)):
                job, task, attempt = in_flight.pop(handle)
                if isinstance(answer, LostWorker):
                    if attempt <= options.retries:  # the job itself may be fine: send it again
                        waiting.appendleft((job, task, attempt + 1))
                        continue
                    result = _lost(job, attempt, answer)
                else:
                    result = _result(job, answer, attempt)
                report.add(job, result)
                if result.status == "failed" and options.fail_fast:
                    stopped = True
            if stopped and in_flight:
                break
    except BaseException:
        engine.close(cancel=True)
        for _job, task, _attempt in in_flight.values():
            remove_parts(task.output)
        raise
    engine.close(cancel=stopped)
    for _job, task, _attempt in in_flight.values():  # stopped by --fail-fast: what was under way is gone
        remove_parts(task.output)
    return stopped


def _out_folder(out: str | os.PathLike[str]) -> Path:
    out_dir = Path(out)
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except (FileExistsError, NotADirectoryError):
        raise OutputError(f"the --out folder {str(out_dir)!r} is a file; give a folder") from None
    except OSError as error:
        raise OutputError(f"cannot make the --out folder {str(out_dir)!r} ({error.strerror}); choose another "
                          "folder") from None
    return out_dir


def run_batch(jobs_path: str | os.PathLike[str], out: str | os.PathLike[str], options: BatchOptions = BatchOptions()
              ) -> int:
    """Make (or, ``dry_run``, check) every job of the jobs file; the exit code: 0 if none failed, else 1.

    Parameters
    ----------
    jobs_path : path-like
        The jobs file (:func:`imagetalk.batch.jobs.read_jobs`).
    out : path-like
        The folder the outputs, their keys and ``results.jsonl`` go to (made if missing).
    options : BatchOptions
        Workers, engine, retries and the rest.

    Raises
    ------
    SettingsError, OutputError
        If the jobs file, the out folder or the Ray cluster cannot be used at all.
    """
    started = time.perf_counter()
    out_dir = _out_folder(out)
    jobs = read_jobs(jobs_path, out_dir)
    report = _Report(out_dir, len(jobs), options)
    tasks: list[tuple[Job, Task]] = []
    stopped = False
    try:
        for job in jobs:
            if job.error is not None:
                report.add(job, Result(job.row, "failed", job.output, None, 0.0, job.error, job.exit_code, "", 0))
                stopped = stopped or options.fail_fast
            elif not options.dry_run and not options.force and _finished(job, out_dir):
                report.add(job, Result(job.row, "skipped", job.output, job.key, 0.0, None, 0, "", 0))
            else:
                output = out_dir / job.output
                output.parent.mkdir(parents=True, exist_ok=True)
                tasks.append((job, Task(job.row, job.argv, str(output.resolve()), job.key, options.dry_run)))
        if tasks and not stopped:
            stopped = _schedule(_engine(options, out_dir, len(tasks)), tasks, report, options)
    finally:
        report.close()
    _summary(report, len(jobs), time.perf_counter() - started, options, stopped)
    return 1 if report.counts["failed"] or stopped else 0


def _summary(report: _Report, total: int, elapsed_s: float, options: BatchOptions, stopped: bool) -> None:
    ok, skipped, failed = report.counts["ok"], report.counts["skipped"], report.counts["failed"]
    rate = f" ({ok / elapsed_s * 60:.1f} jobs/min)" if ok and elapsed_s > 0 else ""
    if options.dry_run:
        line = f"dry run: {ok} of {total} rows check out, {failed} failed, in {elapsed_s:.1f} s"
    else:
        line = (f"batch: {ok} ok, {skipped} skipped, {failed} failed in {elapsed_s:.1f} s{rate}; results in "
                f"{report.path}")
    not_run = total - ok - skipped - failed
    if stopped:
        line += f"; stopped at the first failure (--fail-fast), {not_run} not run"
    print(line, file=sys.stderr)
