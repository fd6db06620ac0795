"""Speech: ``/speak`` (streamed part by part), ``/speak/prepare``, the idle loop and the MP4 download.

``POST /api/s/{id}/speak`` answers NDJSON, one line per part as the voice makes it
(:mod:`imagetalk.web.streaming`; docs/web.md, Streaming). ``"whole": true`` makes the whole utterance
before anything is sent and sends it as a single part, through the same protocol and the same player: the
path before streaming, kept for comparisons (``benchmarks/bench_web.py``).
"""

from __future__ import annotations

import base64
import dataclasses
import json
import secrets
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
from fastapi import APIRouter, Response
from fastapi.responses import StreamingResponse

from imagetalk import pipeline
from imagetalk.errors import ImageTalkError
from imagetalk.types import Speech, Timeline
from imagetalk.web.codec import encode_stream
from imagetalk.web.models import Life, SpeakRequest, VideoRequest, to_settings
from imagetalk.web.sessions import Prepared, Session, Utterance
from imagetalk.web.state import AppState, SessionDep, StateDep, WebError
from imagetalk.web.streaming import StreamedUtterance

__all__ = ["router", "streamed_answer"]

router = APIRouter(prefix="/api/s/{session_id}")

#: The idle loop's silent sound track: only its length matters, so a low rate keeps it small.
_IDLE_RATE = 8000


def _json(payload: dict[str, Any]) -> Response:
    # Straight to bytes: the answers hold long base64 strings that FastAPI's generic encoder would walk.
    return Response(json.dumps(payload, separators=(",", ":")), media_type="application/json")


def _b64(data: bytes) -> str:
    return base64.b64encode(data).decode("ascii")


def _ndjson(message: dict[str, Any], utt: str) -> bytes:
    """One line of the streamed answer: the message with its bytes in base64, and the utterance's key."""
    line = {key: _b64(value) if isinstance(value, bytes) else value for key, value in message.items()}
    line["utt"] = utt
    return json.dumps(line, separators=(",", ":")).encode() + b"\n"


def _speaking(state: AppState, request: SpeakRequest) -> pipeline.Settings:
    """The settings of a request to speak, refused if there is nothing to say."""
    if not request.text.strip():
        raise WebError(400, "type some Chinese text first")
    return to_settings(request, state.settings.fps)


def _whole(text: str, settings: pipeline.Settings) -> Iterator[Speech]:
    """The whole sentence as a single part (the voice is locked by the utterance, which asks for it)."""
    yield pipeline.speak(text, settings.voice, settings.rate)


def _begin(state: AppState, session: Session, request: SpeakRequest, settings: pipeline.Settings,
           started: float) -> tuple[StreamedUtterance, dict[str, Any]]:
    """An utterance and its first part (raises the voice's or the text's error, answered 4xx)."""
    with session.lock:
        view = session.posing_view(request.my_expressions)
    with state.voice_lock:  # the text is read, and the voice loaded if need be, before anything is sent
        parts = (_whole(request.text, settings) if request.whole
                 else pipeline.speak_stream(request.text, settings.voice, settings.rate))

    def touch() -> None:  # a long utterance keeps its session alive while it is being made
        session.last_used = time.monotonic()

    utterance = StreamedUtterance(parts, view, settings, state.seed(), state.settings.lead_s, state.settings.tail_s,
                                  state.voice_lock, started, on_part=touch)
    first = utterance.first()
    state.sample_rates[request.voice] = first["sample_rate"]
    return utterance, first


def _take_prepared(state: AppState, session: Session, request: SpeakRequest) -> Prepared | None:
    """The prepared first part for exactly this request and the face as it is now, if there is one."""
    with session.lock:
        prepared = session.prepared
        if prepared is None or prepared.request != request or request.fresh:
            return None
        session.prepared = None  # used once: the utterance goes on from where it is
        if not prepared.matches(session, request.my_expressions):
            return None
    if not prepared.ready.wait(state.settings.prepare_wait_s) or prepared.first is None:
        return None  # still being made by a stalled request, or it failed: make it afresh
    if time.monotonic() - prepared.made_at > state.settings.prepared_s:
        return None
    return prepared


@router.post("/speak/prepare", status_code=204)
def prepare(session: SessionDep, state: StateDep, request: SpeakRequest):
    """Make the first part of the text typed so far, so that Speak can answer at once.

    The page calls this when the text or a setting changes and the typing pauses. Nothing is sent
    back; a later ``/speak`` with the same body, on the same face, starts from this part.
    """
    settings = _speaking(state, request)
    prepared = Prepared(request, session.face, session.own_expressions(request.my_expressions))
    with session.lock:
        if session.prepared is not None and not session.prepared.ready.is_set():
            # The page sends one at a time; more would only queue on the voice, delaying everyone's Speak.
            raise WebError(429, "a first part is already being made for this face; send the next when it is done")
        session.prepared = prepared  # a newer text replaces an older one
    try:
        prepared.utterance, prepared.first = _begin(state, session, request, settings, time.perf_counter())
        prepared.made_at = time.monotonic()
    except ImageTalkError:
        pass  # Speak will make it again and show the error
    finally:
        prepared.ready.set()
    return Response(status_code=204)


@router.post("/speak")
def speak(session: SessionDep, state: StateDep, request: SpeakRequest):
    """Speak ``request.text``: NDJSON, one line per part (the whole utterance in one part if ``whole``)."""
    started = time.perf_counter()
    settings = _speaking(state, request)
    prepared = _take_prepared(state, session, request)
    if prepared is not None and prepared.utterance is not None and prepared.first is not None:
        utterance = prepared.utterance
        utterance.hand_over(started)
        first = {**prepared.first, "prepared": True, "server_ms": round((time.perf_counter() - started) * 1000, 1)}
    else:
        # Errors before the first part are ordinary JSON errors with a 4xx status.
        utterance, first = _begin(state, session, request, settings, started)
    return streamed_answer(session, utterance, first, settings)


def streamed_answer(session: Session, utterance: StreamedUtterance, first: dict[str, Any],
                    settings: pipeline.Settings) -> StreamingResponse:
    """The NDJSON answer of an utterance whose first message is ``first``; kept for the MP4 once complete.

    Errors after the first part are told in the stream (the status has gone out), as one line.
    """
    key = secrets.token_urlsafe(8)

    def lines() -> Iterator[bytes]:
        yield _ndjson(first, key)
        try:
            for message in utterance.rest():
                yield _ndjson(message, key)
        except ImageTalkError as error:
            yield _ndjson({"type": "error", "error": " ".join(str(error).split())}, key)
            return
        except Exception as error:  # noqa: BLE001 - the status has gone out: the page is told in the stream
            yield _ndjson({"type": "error", "error": f"internal error ({type(error).__name__}); please report it"},
                          key)
            return
        with session.lock:
            session.remember(key, Utterance(utterance.speech, utterance.timeline, settings))

    return StreamingResponse(lines(), media_type="application/x-ndjson")


def _stream(session: Session, view: pipeline.FaceView, speech: Speech, timeline: Timeline, fps: int) -> bytes:
    # Only the poses (and the tongue, the gaze and the head's turn) are needed: the page draws the frames.
    video = pipeline.Video(session.face, speech, timeline, fps)
    tongue = [view.tongue(timeline, index / fps) for index in range(video.n_frames)]
    gaze = [view.gaze(timeline, index / fps) for index in range(video.n_frames)]
    head = [view.head_turn(timeline, index / fps) for index in range(video.n_frames)]
    return encode_stream(pipeline.offsets(video, view), fps, tongue=tongue, gaze=gaze, head=head)


@router.post("/idle")
def idle(session: SessionDep, state: StateDep, request: Life):
    """The idle face for the page to loop: blinks, head motion and jitter, no speech."""
    fps, length_s = state.settings.fps, state.settings.idle_loop_s
    settings = to_settings(request, fps)
    timeline = pipeline.idle_timeline(length_s, settings, state.seed())
    silence = Speech(np.zeros(round(length_s * _IDLE_RATE), np.float32), _IDLE_RATE, (), (), "none")
    with session.lock:
        stream = _stream(session, session.posing_view(request.my_expressions), silence, timeline, fps)
    return _json({"duration": length_s, "fps": fps, "stream": _b64(stream), "stream_bytes": len(stream)})


@router.post("/video")
def video(session: SessionDep, request: VideoRequest):
    """The MP4 of a kept utterance: the same speech and timeline the page played."""
    utterance = session.utterances.get(request.utt)
    if utterance is None:
        raise WebError(404, "that utterance is no longer kept; press Speak again, then download")
    with tempfile.TemporaryDirectory(prefix="imagetalk-web-") as folder:
        path = Path(folder) / "talk.mp4"
        settings = dataclasses.replace(utterance.settings, frame=request.frame)
        pipeline.video_of(session.face, utterance.speech, utterance.timeline, settings).save(path)
        data = path.read_bytes()
    return Response(data, media_type="video/mp4",
                    headers={"Content-Disposition": 'attachment; filename="imagetalk.mp4"'})
