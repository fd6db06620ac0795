"""Frames drawn on several threads at once, and handed on in order (issue 21).

One thread drawing every frame was the longest chain of ``imagetalk say``: beside it the encoder and the
voice left a core idle a third of the time on a small face. The renderer's kernels (numba, OpenCV) leave
the interpreter lock while they work, so a second thread drawing every other frame fills that time. A
renderer reuses its buffers, so each thread draws with a view of its own (the same face and poser, a
renderer of its own), and each frame depends only on its time: the frames are the same, bit for bit, as
drawn one by one.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import threading
from collections.abc import Iterator, Sequence
from queue import Empty, Full, Queue
from typing import TYPE_CHECKING

import numpy as np

from imagetalk.types import Timeline

if TYPE_CHECKING:
    from imagetalk.view import FaceView

__all__ = ["draw_frames", "drawing_threads"]

#: Most frames drawn at once. Each thread keeps a renderer (its maps and copies of the picture: the 60 s
#: job's peak rose 3-5 MB with a second one at 512 px); past the cores the threads only take turns.
MOST_DRAWING_THREADS = 4
#: Frames each thread may draw ahead of the one handed on.
_AHEAD = 2


def drawing_threads() -> int:
    """How many frames :func:`draw_frames` draws at once by default: the cores this process may use, at most
    :data:`MOST_DRAWING_THREADS`, and at most ``OMP_NUM_THREADS`` where that is set.

    A batch worker is given one core (``imagetalk batch`` sets ``OMP_NUM_THREADS=1`` in its workers, and Ray
    sets it in its actors): its jobs then draw on one thread, and the workers do not fight over the cores.
    """
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    limit = os.environ.get("OMP_NUM_THREADS", "")
    if limit.strip().isdigit() and int(limit) > 0:
        cores = min(cores, int(limit))
    return max(1, min(MOST_DRAWING_THREADS, cores))


def draw_frames(view: FaceView, timeline: Timeline, times_s: Sequence[float], threads: int | None = None
                ) -> Iterator[np.ndarray]:
    """``view.frame(timeline, t)`` for each of ``times_s``, in order, drawn on ``threads`` threads at once.

    Parameters
    ----------
    view : FaceView
        Draws the first thread's frames; the others draw with views of their own, made once per view.
    timeline : Timeline
    times_s : sequence of float
        The frames' times.
    threads : int, optional
        How many frames are drawn at once; :func:`drawing_threads` if ``None``. With one, or one frame,
        the frames are drawn on the caller's thread and no thread is started.

    Yields
    ------
    (H, W, 3) uint8 array
        Each frame, in the order of ``times_s``. An error raised drawing a frame is raised in its place.
        Closing the iterator early stops the threads.
    """
    threads = min(drawing_threads() if threads is None else max(1, int(threads)), len(times_s))
    if threads <= 1:
        for time_s in times_s:
            yield view.frame(timeline, time_s)
        return
    views = [view, *_twins(view, threads - 1)]
    stop = threading.Event()
    queues: list[Queue] = [Queue(maxsize=_AHEAD) for _ in views]

    def draw(own: FaceView, share: Queue, first: int) -> None:
        try:
            for time_s in times_s[first::threads]:
                _put(share, own.frame(timeline, time_s), stop)
                if stop.is_set():
                    return
        except BaseException as error:  # handed to the caller, which raises it in the frame's place
            _put(share, _Failed(error), stop)

    workers = [threading.Thread(target=draw, args=(own, share, first), name=f"imagetalk-draw-{first}", daemon=True)
               for first, (own, share) in enumerate(zip(views, queues, strict=True))]
    for worker in workers:
        worker.start()
    try:
        for index in range(len(times_s)):
            item = queues[index % threads].get()
            if isinstance(item, _Failed):
                raise item.error
            yield item
    finally:
        stop.set()
        for share in queues:  # a worker waiting for room sees the stop within its timeout
            with contextlib.suppress(Empty):
                while True:
                    share.get_nowait()
        for worker in workers:
            worker.join()


def _twins(view: FaceView, count: int) -> list[FaceView]:
    """``count`` more views of ``view``'s face, each to make a renderer of its own; made once, then kept."""
    # FaceView is frozen: kept in its __dict__, as functools.cached_property keeps its renderer.
    twins = view.__dict__.setdefault("_twin_views", [])
    while len(twins) < count:
        twins.append(dataclasses.replace(view))
    return twins[:count]


class _Failed:
    """A drawing thread's error, in the place of the frame it failed on."""

    def __init__(self, error: BaseException) -> None:
        self.error = error


def _put(share: Queue, item: object, stop: threading.Event) -> None:
    """Put ``item`` in ``share`` once there is room, unless the drawing is stopped first."""
    while not stop.is_set():
        try:
            share.put(item, timeout=0.1)
            return
        except Full:
            continue
