"""One job, as a worker runs it: the say command's own body, its output made atomic and its key kept.

The same functions run in a local pool's process and in a Ray actor. A worker warms its models once
(:func:`warm_up`); each job then costs only its own work. A job's mistakes (:class:`ImageTalkError`)
come back as a failed :class:`Outcome` with the line ``imagetalk say`` prints; only a lost worker is
retried, by the driver, which sees the process die.
"""

from __future__ import annotations

import contextlib
import os
import socket
import time
from dataclasses import dataclass
from pathlib import Path

from imagetalk.errors import ImageTalkError

__all__ = ["Task", "Outcome", "warm_up", "run_task", "remove_parts", "worker_name"]


@dataclass(frozen=True)
class Task:
    """What a worker is sent: plain strings only, so it pickles small and the same for Ray and a pool.

    Attributes
    ----------
    row : int
        The job's row in the jobs file.
    argv : tuple of str
        The ``imagetalk say`` arguments (input paths absolute, ``--output`` inside the out folder).
    output : str
        The video's absolute path.
    key : str or None
        The job's key, written beside the video once it is complete.
    dry_run : bool
        Only check the row (its files, its options, its face): speak and render nothing.
    """

    row: int
    argv: tuple[str, ...]
    output: str
    key: str | None
    dry_run: bool = False


@dataclass(frozen=True)
class Outcome:
    """What a worker sends back: never the video's bytes, only whether it is there.

    Attributes
    ----------
    row : int
        The job's row.
    ok : bool
        The video and its key were written (or, in a dry run, the row checks out).
    seconds : float
        The job's time in the worker.
    worker : str
        ``host:pid`` of the process that ran it.
    error : str or None
        The one-line message, as ``imagetalk say`` prints it (without ``imagetalk:``).
    exit_code : int
        The exit code ``imagetalk say`` would give.
    """

    row: int
    ok: bool
    seconds: float
    worker: str
    error: str | None = None
    exit_code: int = 0


def worker_name() -> str:
    """``host:pid``: where a job ran, for ``results.jsonl``."""
    return f"{socket.gethostname()}:{os.getpid()}"


def warm_up(one_thread: bool = True, speak: bool = True) -> None:
    """Load what every job needs once per worker: the pipeline, the face finder, the default voice, the renderer.

    Parameters
    ----------
    one_thread : bool
        Hold numerical libraries to one thread each: a worker is given one core, and N workers with N threads
        each would fight over the cores (Ray sets this for its actors itself).
    speak : bool
        Also load the default voice and the renderer (a dry run needs only the face finder).
    """
    if one_thread:
        for name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
            os.environ.setdefault(name, "1")
    os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "3")
    from importlib import resources

    from imagetalk import pipeline
    from imagetalk.settings import Settings

    face_file = resources.files("imagetalk").joinpath("data", "faces", "demo_face.png")
    with resources.as_file(face_file) as face_path:
        pixels, name = pipeline.read_face(face_path)
    face = pipeline.fit_face(pixels, name)
    if not speak:
        return
    video = pipeline.say(face, "你好", Settings(size=64, fps=10))
    next(iter(video.frames()))  # the renderer's compiled kernels, loaded from numba's cache


def remove_parts(output: str | os.PathLike[str]) -> None:
    """Remove the half-written temporary files of ``output`` (``.NAME.*.part.mp4``) left by a killed worker.

    Safe because no two jobs of a batch share an output, and a job is run by one worker at a time.
    """
    target = Path(output)
    for part in target.parent.glob(f".{target.stem}.*.part{target.suffix}"):
        with contextlib.suppress(OSError):
            part.unlink()


def _check_row(args, text: str | None) -> None:
    """A dry run: everything ``say`` checks before it speaks, and the face found, but no voice and no video."""
    from imagetalk import pipeline
    from imagetalk.say_command import check_recording, points_of, settings_of

    pipeline.check_video_output(args.output)
    settings_of(args)
    if args.from_timeline:
        pipeline.load_timeline(args.from_timeline)
    pipeline.expression_pool(args.pool)
    check_recording(args.audio)
    if text is not None:
        pipeline.items_json(text)  # the text stage reads it: empty or unspeakable text fails here, as in say
    pixels, name = pipeline.read_face(args.image, args.frame_time)
    pipeline.fit_face(pixels, name, args.mask, args.box, points_of(args.points), args.face)


def _write_key(output: str, key: str) -> None:
    from imagetalk.batch.jobs import key_path
    from imagetalk.files import atomic_path

    with atomic_path(key_path(output)) as temp:
        temp.write_text(key + "\n", encoding="ascii")


def run_task(task: Task) -> Outcome:
    """Run one job: parse its row as ``say`` does, then check it (dry run) or make its video and key.

    The old key goes first, so a video half-replaced by a killed job is never taken for finished; the video
    is written under a temporary name and renamed (:func:`imagetalk.files.atomic_path`), the key last.
    """
    from imagetalk.batch.jobs import key_path, parse_say
    from imagetalk.say_command import run_say, text_of

    started = time.perf_counter()
    try:
        args = parse_say(task.argv)
        text = text_of(args)
        if task.dry_run:
            _check_row(args, text)
        else:
            key_path(task.output).unlink(missing_ok=True)
            remove_parts(task.output)
            args.quiet = True
            run_say(args, args.image, text, args, one_video=False)  # the worker keeps its models for the next job
            if task.key is not None:
                _write_key(task.output, task.key)
    except ImageTalkError as error:
        return Outcome(task.row, False, time.perf_counter() - started, worker_name(), str(error), error.exit_code)
    except Exception as error:  # noqa: BLE001 - a bug fails its job, not the batch; the message says so
        message = f"internal error ({type(error).__name__}: {error}); please report it with this row"
        return Outcome(task.row, False, time.perf_counter() - started, worker_name(), message, 1)
    return Outcome(task.row, True, time.perf_counter() - started, worker_name())
