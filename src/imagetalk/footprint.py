"""A one-shot process's memory: letting go of the models each step is done with (issue 21).

``imagetalk say`` fits the face once and speaks once while it draws the frames. The face models and the
voice's would otherwise stay resident to the end (the voice alone about 140 MB once it has run); each can
be dropped as soon as its step is over. Dropping changes no output: a model used
again is loaded again, as on first use. The measurements are in ``docs/performance.md``.
"""

from __future__ import annotations

import contextlib
import ctypes
import gc
import os
import sys
from collections.abc import Iterator

from imagetalk.files import return_freed_memory

__all__ = ["before_speaking", "one_video", "limit_malloc_arenas", "release_face_models", "release_speech_models",
           "return_freed_memory"]

_M_ARENA_MAX = -8  # glibc's mallopt parameter (malloc.h)


def limit_malloc_arenas(arenas: int = 2) -> None:
    """Let threads started from now on share at most ``arenas`` glibc malloc arenas (elsewhere: nothing).

    glibc gives each thread that allocates at the same time as another an arena of its own (up to eight a
    core), and each arena keeps its freed memory apart. With the voice, the drawing and the encoder on three
    threads that cost about 25 MB of peak (60 s job: 525 against 500 MB with ``MALLOC_ARENA_MAX=2``).
    """
    with contextlib.suppress(OSError, AttributeError):
        ctypes.CDLL("libc.so.6").mallopt(_M_ARENA_MAX, arenas)


def before_speaking() -> None:
    """For a process that makes one video, once the face is fitted: drop the face models, few malloc arenas.

    :func:`release_face_models`, then :func:`limit_malloc_arenas` before the voice's and the encoder's
    threads start, and what is loaded so far is moved out of the garbage collector's sight (``gc.freeze``;
    :func:`release_speech_models` lets it see it again for the one collection that drops the voice). The
    neural voice, when it loads, takes a core fewer than the machine has (the drawing has that one:
    :func:`imagetalk.speech.set_neural_threads`) and drops its first-block vocoder once the first piece is
    made (:func:`imagetalk.speech.keep_head_vocoder`). Process-wide, hence only here: a
    Python caller of :func:`imagetalk.streamed.save_said` keeps its voice as it was.
    """
    from imagetalk.speech import keep_head_vocoder, set_neural_threads

    release_face_models()
    limit_malloc_arenas()
    set_neural_threads(max(1, min(4, (os.cpu_count() or 2) - 1)))
    keep_head_vocoder(False)
    # What is loaded by now (the text front end's dictionaries, the libraries: about 240,000 objects) lives
    # to the end, yet every full collection walked it, holding the interpreter lock and so stopping the
    # drawing: 11 of them took 0.89 s of a 10 s job, up to 0.12 s each. Frozen, the collector skips it.
    gc.freeze()


@contextlib.contextmanager
def one_video() -> Iterator[None]:
    """:func:`before_speaking` for the block; the voice's process-wide settings and the collector are put back after it.

    The models dropped stay dropped (a later use loads them again); the malloc arenas stay limited.
    """
    from imagetalk.speech import keep_head_vocoder, set_neural_threads

    before_speaking()
    try:
        yield
    finally:
        set_neural_threads(None)
        keep_head_vocoder(True)
        gc.unfreeze()


def release_face_models() -> None:
    """Drop the face detectors', face mesh's and iris model's interpreters, if loaded, and give the memory back.

    For after the fit, in a process that will not fit another face.
    """
    landmarks, iris = sys.modules.get("imagetalk.face.landmarks"), sys.modules.get("imagetalk.face.iris")
    if landmarks is not None:
        landmarks.release_models()
    if iris is not None:
        iris.release_model()
    return_freed_memory()


def release_speech_models() -> None:
    """Drop the text front end's polyphone model and every loaded voice model, and give the memory back.

    For once the speech is made, in a process that will not speak again; never while a voice is speaking.
    The voice's interpreters hold about 140 MB once they have run, g2pM's tables 11 MB
    (:func:`imagetalk.speech.release_voices`, :func:`imagetalk.text.g2pm.polyphone_model`).
    """
    g2pm = sys.modules.get("imagetalk.text.g2pm")
    if g2pm is not None:
        g2pm.polyphone_model.cache_clear()
    from imagetalk.speech import release_voices

    frozen = gc.get_freeze_count() > 0  # by before_speaking
    gc.unfreeze()  # what was frozen may hold the models in a cycle: the collection that drops them must see it
    release_voices()
    if frozen:
        gc.freeze()
