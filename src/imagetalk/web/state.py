"""One web app's state and fixed choices, reached by the routes through FastAPI dependencies.

Each :func:`imagetalk.web.app.create_app` makes its own :class:`AppState` (on ``app.state.imagetalk``),
so two apps in one process share no sessions, prepared parts or settings. What they do share is the
voices themselves: :mod:`imagetalk.pipeline` loads each voice once per process, so the lock that keeps
one piece of speech at a time is one per process too (:data:`VOICE_LOCK`).
"""

from __future__ import annotations

import functools
import secrets
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Annotated

from fastapi import Depends, Request

from imagetalk import pipeline
from imagetalk.types import TalkMask
from imagetalk.web.sessions import Session, SessionStore

__all__ = ["WebSettings", "AppState", "WebError", "VOICE_LOCK", "get_state", "get_session", "StateDep",
           "SessionDep", "generic_mask"]

#: The voices are not known to be thread-safe (LiteRT interpreters are not), and every app in the process
#: speaks with the same voice objects: one piece of speech at a time, process-wide.
VOICE_LOCK = threading.Lock()

_MB = 1024 * 1024


@dataclass(frozen=True)
class WebSettings:
    """The web app's fixed choices; the only copy of each.

    Attributes
    ----------
    fps : int
        Frames per second of every vertex stream (and of the MP4).
    lead_s : float
        The longest silence before the first sound. The lead is only the time the mouth needs to move from
        rest into the first syllable's shape (paper §4.1, rule 1; ``pipeline.lead_for``), because every
        millisecond of it adds to the wait for the first sound (the live player does the same).
    tail_s : float
        Silence after the last sound, time for the mouth to close (``pad_speech``'s default).
    idle_loop_s : float
        Length of the idle stream the page loops while the face is not speaking.
    prepared_s : float
        A first part made while the text was typed is used by Speak only this long after it was made.
    prepare_wait_s : float
        Speak waits at most this long for a first part that is still being made, then makes its own.
    max_upload_bytes, max_mask_bytes : int
        The largest image or recording, and the largest mask file, accepted.
    max_recording_s : float
        The longest recording the page may have spoken (``imagetalk say --audio`` takes 30 minutes): the whole
        recording is aligned and animated before its first sound is sent.
    max_image_side : int
        The largest image side in pixels, read from the header before decoding.
    """

    fps: int = pipeline.Settings().fps
    lead_s: float = pipeline.PLAYBACK_LEAD_S
    tail_s: float = pipeline.TAIL_S
    idle_loop_s: float = 10.0
    prepared_s: float = 120.0
    prepare_wait_s: float = 5.0
    max_upload_bytes: int = 20 * _MB
    max_mask_bytes: int = 2 * _MB
    max_image_side: int = 8000
    max_recording_s: float = 10 * 60.0


def _random_seed() -> int:
    return secrets.randbelow(2**31)


@dataclass
class AppState:
    """Everything one web app holds between requests.

    Attributes
    ----------
    sessions : SessionStore
        The users' faces, by random id; each holds its own prepared first part.
    settings : WebSettings
    voice_lock : threading.Lock
        Held while a voice speaks (by default :data:`VOICE_LOCK`, see the module's docstring).
    sample_rates : dict of str to int
        Each voice's sample rate once it has spoken in this app, so the page can open its audio output at
        that rate before the first Speak.
    seed : callable
        A fresh seed for each utterance's blinks, head motion and perturbation (random; fixed in tests).
    """

    sessions: SessionStore
    settings: WebSettings = field(default_factory=WebSettings)
    voice_lock: threading.Lock = VOICE_LOCK
    sample_rates: dict[str, int] = field(default_factory=dict)
    seed: Callable[[], int] = _random_seed

    def session(self, session_id: str) -> Session:
        """The session called ``session_id``; a 404 :class:`WebError` if it expired or never was."""
        session = self.sessions.get(session_id)
        if session is None:
            raise WebError(404, "this face's session has expired or is unknown; choose the image again")
        return session


class WebError(Exception):
    """A request the page made wrongly or too late; shown to the user as one line, with ``status``."""

    def __init__(self, status: int, message: str) -> None:
        super().__init__(message)
        self.status = status


@functools.lru_cache(maxsize=1)
def generic_mask() -> TalkMask:
    """The packaged Talk Mask (package data, the same for every app), read once."""
    return pipeline.load_talk_mask()


# Async, so that FastAPI calls them on the event loop instead of sending each to a worker thread.
async def get_state(request: Request) -> AppState:
    """The app's state (a FastAPI dependency)."""
    return request.app.state.imagetalk


StateDep = Annotated[AppState, Depends(get_state)]


async def get_session(session_id: str, state: StateDep) -> Session:
    """The session named in the path (a FastAPI dependency); 404 if it is unknown."""
    return state.session(session_id)


SessionDep = Annotated[Session, Depends(get_session)]
