"""Per-user state of the web app, kept apart, expired and cleaned up.

A session is created when a face is uploaded and is named by a random id
(128 bits), never by anything the user typed. Sessions idle for longer than
``idle_s`` are dropped, and when there are more than ``max_sessions`` the
least recently used goes first.
"""

from __future__ import annotations

import contextlib
import ctypes
import gc
import secrets
import threading
import time
from collections import OrderedDict
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from imagetalk.pipeline import Face, FaceView
from imagetalk.types import Speech, Timeline

__all__ = ["Session", "SessionStore", "Utterance"]

_MAX_UNDO = 100
_MAX_UTTERANCES = 3


@dataclass
class Utterance:
    """What was spoken, kept so that the MP4 download shows exactly what the page showed."""

    speech: Speech
    timeline: Timeline
    settings: Any


@dataclass
class Session:
    """One user's face, its automatic fit, the undo history and the user's edited expressions."""

    id: str
    face: Face
    auto_mask: Any
    history: list[Any] = field(default_factory=list)
    user_expressions: dict[str, np.ndarray] = field(default_factory=dict)
    utterances: OrderedDict[str, Utterance] = field(default_factory=OrderedDict)
    image_png: bytes = b""
    lock: threading.RLock = field(default_factory=threading.RLock)
    last_used: float = field(default_factory=time.monotonic)
    #: The first part of what the page will likely speak next, made while the text was typed (web/app.py).
    prepared: Any = None
    _view: FaceView | None = None

    @property
    def view(self) -> FaceView:
        """The face's view for the current mask, made once per mask (the page draws; the server only poses)."""
        if self._view is None or self._view.face is not self.face:
            self._view = FaceView.of(self.face)
        return self._view

    def set_mask(self, mask: Any) -> None:
        """Make ``mask`` current; the previous one goes on the undo stack."""
        self.history.append(self.face.mask)
        del self.history[:-_MAX_UNDO]
        self.face = Face(self.face.image, mask)

    def undo(self) -> bool:
        if not self.history:
            return False
        self.face = Face(self.face.image, self.history.pop())
        return True

    def remember(self, key: str, utterance: Utterance) -> None:
        self.utterances[key] = utterance
        while len(self.utterances) > _MAX_UTTERANCES:
            self.utterances.popitem(last=False)


def _release_memory() -> None:
    """Ask glibc to return freed memory to the system (elsewhere a no-op)."""
    with contextlib.suppress(OSError, AttributeError):
        ctypes.CDLL("libc.so.6").malloc_trim(0)


class SessionStore:
    """Sessions by random id, least recently used first out."""

    def __init__(self, max_sessions: int = 8, idle_s: float = 30 * 60) -> None:
        self.max_sessions = max_sessions
        self.idle_s = idle_s
        self._sessions: OrderedDict[str, Session] = OrderedDict()
        self._lock = threading.Lock()
        self._busy: dict[str, int] = {}  # requests in flight per session id
        # Expiry must not wait for the next request: an idle server would keep every face and video.
        sweeper = threading.Thread(target=self._sweep_forever, name="imagetalk-session-sweeper", daemon=True)
        sweeper.start()

    def _sweep_forever(self) -> None:
        while True:
            time.sleep(min(max(self.idle_s / 4, 0.05), 60.0))
            self.sweep()

    def sweep(self) -> int:
        """Drop expired sessions now and give their memory back to the system; returns how many went."""
        with self._lock:
            before = len(self._sessions)
            self._expire()
            dropped = before - len(self._sessions)
        if dropped:
            gc.collect()
            _release_memory()
        return dropped

    def __len__(self) -> int:
        return len(self._sessions)

    def create(self, face: Face, image_png: bytes) -> Session:
        session = Session(secrets.token_urlsafe(16), face, face.mask, image_png=image_png)
        with self._lock:
            self._expire()
            self._sessions[session.id] = session
            while len(self._sessions) > self.max_sessions:
                self._sessions.popitem(last=False)
        return session

    def get(self, session_id: str) -> Session | None:
        with self._lock:
            # The request asking for this session is itself in flight: that alone does not keep it alive.
            self._expire(asking=session_id)
            session = self._sessions.get(session_id)
            if session is not None:
                session.last_used = time.monotonic()
                self._sessions.move_to_end(session_id)
            return session

    def begin(self, session_id: str) -> None:
        """A request on this session has started: it is busy, not idle, until :meth:`end`."""
        with self._lock:
            self._busy[session_id] = self._busy.get(session_id, 0) + 1

    def end(self, session_id: str) -> None:
        """A request on this session has ended: its idle time starts now."""
        with self._lock:
            left = self._busy.get(session_id, 1) - 1
            if left > 0:
                self._busy[session_id] = left
            else:
                self._busy.pop(session_id, None)
            session = self._sessions.get(session_id)
            if session is not None:
                session.last_used = time.monotonic()

    def _expire(self, asking: str | None = None) -> None:
        """Drop idle sessions, but none with a request in flight other than ``asking``'s own lookup."""
        cutoff = time.monotonic() - self.idle_s
        for key in [key for key, session in self._sessions.items()
                    if session.last_used < cutoff and self._busy.get(key, 0) <= (key == asking)]:
            del self._sessions[key]
