"""The web app: ``imagetalk serve`` (see docs/web.md).

The server owns the pipeline; the browser owns the drawing. Per face the
server sends the image and the fitted mask once; per utterance it streams the
audio (WAV) and the vertex stream (:mod:`imagetalk.web.codec`) part by part as
the voice makes them (:mod:`imagetalk.web.streaming`), and the page plays the
parts back to back with Web Audio and warps the image with WebGL in time with
the sound's clock.

Everything here sits on :mod:`imagetalk.pipeline` (plus the mask editing
functions of :mod:`imagetalk.face.edit`); nothing of the pipeline is redone.
"""

from __future__ import annotations

import asyncio
import base64
import dataclasses
import functools
import json
import math
import os
import secrets
import tempfile
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Annotated, Any, Literal

import cv2
import numpy as np
from fastapi import FastAPI, File, Request, UploadFile
from fastapi.exceptions import RequestValidationError
from fastapi.responses import FileResponse, JSONResponse, Response, StreamingResponse
from fastapi.staticfiles import StaticFiles
from pydantic import BaseModel, ConfigDict, Field
from starlette.exceptions import HTTPException as StarletteHTTPException

from imagetalk import pipeline
from imagetalk.errors import ImageTalkError, MaskFileError, SettingsError
from imagetalk.face.edit import drag_fitted, fitted_box, move_box
from imagetalk.face.mask import signed_areas
from imagetalk.types import EmotionSegment, ExpressionPool, MouthKey, Speech, Timeline
from imagetalk.web.codec import encode_stream, sniff_image, wav_bytes
from imagetalk.web.sessions import Session, SessionStore, Utterance
from imagetalk.web.streaming import StreamedUtterance

__all__ = ["create_app", "serve", "MAX_UPLOAD_BYTES", "MAX_IMAGE_SIDE", "MAX_TEXT_CHARS"]

MAX_UPLOAD_BYTES = 20 * 1024 * 1024
MAX_IMAGE_SIDE = 8000
MAX_TEXT_CHARS = 2000
MAX_MASK_BYTES = 2 * 1024 * 1024
IDLE_S = 10.0
#: The longest silence before the first sound. The lead is only the time the mouth needs to move from rest
#: into the first syllable's shape (paper §4.1, rule 1; ``pipeline.lead_for``), because every millisecond
#: of it adds to the wait for the first sound (the live player does the same).
LEAD_S = 0.1
#: Silence after the last sound, time for the mouth to close (``pad_speech``'s default).
TAIL_S = 0.35
FPS = 30
#: A first part made while the text was typed is used by Speak only this long after it was made.
PREPARED_S = 120.0
#: Speak waits at most this long for a first part that is still being made, then makes its own.
PREPARE_WAIT_S = 5.0
STATIC = Path(__file__).resolve().parent / "static"

CSP = ("default-src 'self'; script-src 'self'; style-src 'self'; img-src 'self' blob: data:; "
       "media-src 'self' blob:; connect-src 'self'; object-src 'none'; base-uri 'none'; "
       "frame-ancestors 'none'; form-action 'self'")
SECURITY_HEADERS = {"Content-Security-Policy": CSP, "X-Content-Type-Options": "nosniff",
                    "Referrer-Policy": "no-referrer", "X-Frame-Options": "DENY",
                    "Cross-Origin-Opener-Policy": "same-origin"}

# The voices are not known to be thread-safe (LiteRT interpreters are not): one piece of speech at a time.
_SPEECH_LOCK = threading.Lock()
#: Each voice's sample rate once it has spoken, so the page can open its audio output at that rate.
_SAMPLE_RATES: dict[str, int] = {}


class WebError(Exception):
    """A request the page made wrongly or too late; shown to the user as one line."""

    def __init__(self, status: int, message: str) -> None:
        super().__init__(message)
        self.status = status


class Life(BaseModel):
    """The switches that shape an utterance or the idle loop."""

    model_config = ConfigDict(extra="forbid")
    voice: Literal["neural", "espeak"] = "neural"
    rate: float = Field(1.0, ge=0.5, le=2.0, allow_inf_nan=False)
    emotion: str = ""
    strength: float = Field(0.7, ge=0.0, le=1.0, allow_inf_nan=False)
    coarticulation: Literal["continuous", "neutral"] = "continuous"
    blink: bool = True
    head: float = Field(1.0, ge=0.0, le=2.0, allow_inf_nan=False)
    jitter: float = Field(1.0, ge=0.0, le=5.0, allow_inf_nan=False)
    my_expressions: bool = True


class SpeakRequest(Life):
    text: str = Field(..., max_length=MAX_TEXT_CHARS)


class StreamRequest(SpeakRequest):
    #: One part holding the whole sentence (the path before streaming; for comparisons).
    whole: bool = False
    #: Make it all afresh, even if its first part was prepared while the text was typed (for comparisons).
    fresh: bool = False


class VideoRequest(BaseModel):
    utt: str = Field(..., max_length=64)


Coordinate = Annotated[float, Field(ge=-1e5, le=1e5, allow_inf_nan=False)]


class DragRequest(BaseModel):
    index: int = Field(..., ge=0, lt=10_000)
    x: Coordinate
    y: Coordinate
    force: bool = True
    commit: bool = False


class BoxRequest(BaseModel):
    x: Coordinate
    y: Coordinate
    w: float = Field(..., ge=4.0, le=1e5, allow_inf_nan=False)
    h: float = Field(..., ge=4.0, le=1e5, allow_inf_nan=False)
    commit: bool = False


class ExpressionRequest(BaseModel):
    vertices: list[tuple[Coordinate, Coordinate]] = Field(..., max_length=10_000)


# --------------------------------------------------------------------------- helpers


def _settings(life: Life) -> pipeline.Settings:
    try:
        return pipeline.Settings(
            fps=FPS, voice=life.voice, rate=life.rate,
            timing=pipeline.TimingRules(coarticulation=life.coarticulation),
            life=pipeline.LifeSettings(blink=life.blink, head=life.head, jitter_px=life.jitter),
            emotions=((life.emotion, life.strength),) if life.emotion else ())
    except ValueError as error:  # SettingsError is an ImageTalkError; the dataclasses raise ValueError
        raise WebError(400, str(error)) from None


@functools.lru_cache(maxsize=1)
def _generic():
    return pipeline.load_talk_mask()


def _rotation(angle: float) -> np.ndarray:
    cos, sin = math.cos(angle), math.sin(angle)
    return np.array([[cos, -sin], [sin, cos]])


def _mask_json(session: Session) -> dict[str, Any]:
    mask = session.face.mask
    return {"vertices": np.round(mask.vertices_px, 3).tolist(), "box": [round(v, 3) for v in fitted_box(mask)],
            "angle": mask.angle_rad, "source": mask.source, "undo": len(session.history)}


def _view(session: Session, life: Life | None = None) -> pipeline.FaceView:
    view = session.view
    if session.user_expressions and (life is None or life.my_expressions):
        pool = ExpressionPool({**view.poser.pool.offsets, **session.user_expressions})
        view = dataclasses.replace(view, poser=dataclasses.replace(view.poser, pool=pool))
    return view


def _own_expressions(session: Session, life: Life) -> dict[str, np.ndarray]:
    return dict(session.user_expressions) if life.my_expressions else {}


@dataclasses.dataclass
class _Prepared:
    """The first part of an utterance, made from the text typed so far, before Speak was pressed."""

    request: StreamRequest
    face: pipeline.Face  # what its poses were made from ...
    expressions: dict[str, np.ndarray]  # ... (edits replace these objects, so identity tells a change)
    ready: threading.Event = dataclasses.field(default_factory=threading.Event)
    made_at: float = 0.0
    utterance: StreamedUtterance | None = None
    first: dict[str, Any] | None = None

    def matches(self, session: Session, life: Life) -> bool:
        """Whether the face and the expressions are still those it was made with."""
        now = _own_expressions(session, life)
        return (self.face is session.face and now.keys() == self.expressions.keys()
                and all(now[name] is self.expressions[name] for name in now))


def _stream(session: Session, view: pipeline.FaceView, speech, timeline: Timeline) -> bytes:
    # Only the poses are needed: the page draws the frames.
    return encode_stream(pipeline.offsets(pipeline.Video(session.face, speech, timeline, FPS), view), FPS)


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


def _whole(text: str, settings: pipeline.Settings) -> Iterator[Speech]:
    """The whole sentence as a single part (the voice locks itself out through the caller)."""
    yield pipeline.speak(text, settings.voice, settings.rate)


def _folded(vertices: np.ndarray, triangles: np.ndarray, area: float) -> np.ndarray:
    """Triangles turned over (clockwise on screen, y down), as a mask file loader would refuse them."""
    return signed_areas(vertices, triangles) < -1e-6 * area


def _read_limited(upload: UploadFile, limit: int, what: str) -> bytes:
    data = upload.file.read(limit + 1)
    if len(data) > limit:
        raise WebError(413, f"the {what} is larger than {limit // (1024 * 1024)} MB; choose a smaller file")
    if not data:
        raise WebError(400, f"the {what} is empty; choose another file")
    return data


def _decode_face(data: bytes) -> pipeline.Face:
    kind, size = sniff_image(data)
    if not kind:
        raise WebError(415, "that file is not a PNG, JPEG, WebP, GIF or BMP image; choose a photo or drawing of a face")
    if size is not None and max(size) > MAX_IMAGE_SIDE:
        raise WebError(413, f"the image is {size[0]}x{size[1]} pixels; the limit is {MAX_IMAGE_SIDE} pixels a side")
    with tempfile.TemporaryDirectory(prefix="imagetalk-web-") as folder:
        path = Path(folder) / f"upload.{kind}"
        path.write_bytes(data)
        try:
            image, _ = pipeline.read_face(path)
            if max(image.shape[:2]) > MAX_IMAGE_SIDE:
                raise WebError(413, f"the image is {image.shape[1]}x{image.shape[0]} pixels; the limit is "
                               f"{MAX_IMAGE_SIDE} pixels a side")
            return pipeline.fit_face(image, "the uploaded image")
        except ImageTalkError as error:
            raise WebError(400, str(error).replace(repr(str(path)), "the uploaded image")
                           .replace(str(path), "the uploaded image")) from None


def _png(image: np.ndarray) -> bytes:
    ok, encoded = cv2.imencode(".png", cv2.cvtColor(image, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_PNG_COMPRESSION, 1])
    if not ok:
        raise WebError(500, "the image could not be encoded for the page")
    return encoded.tobytes()


def _expression_names(session: Session) -> dict[str, list[str]]:
    names = list(session.view.poser.pool.names)
    emotions = [name for name in names if name in pipeline.EMOTIONS]
    return {"mouth": [name for name in names if name not in emotions and name != "blink"],
            "emotion": emotions, "eyes": [name for name in names if name == "blink"]}


def _expression_pose(session: Session, name: str) -> np.ndarray:
    view = _view(session)
    if name not in view.poser.pool.offsets:
        raise WebError(404, f"there is no expression {name!r}; choose one from the list")
    if name in pipeline.EMOTIONS:
        timeline = Timeline(2.0, (MouthKey(0.0, "rest"),), emotions=(EmotionSegment(-1.0, 3.0, name, 1.0),))
    else:
        timeline = Timeline(2.0, (MouthKey(0.0, name, 1.0),))
    return view.pose(timeline, 1.0)


# --------------------------------------------------------------------------- the app


class _BodyLimit:
    """Refuse request bodies over a limit, or arriving too slowly (a slow-loris upload ties up a worker).

    The size is counted as the body arrives, with or without Content-Length. After a few seconds' grace
    the body must keep coming at ``min_rate`` bytes per second on average, and no gap may exceed
    ``idle_s``.
    """

    def __init__(self, app, limit: int, min_rate: float = 16 * 1024, grace_s: float = 5.0, idle_s: float = 10.0):
        self.app, self.limit, self.min_rate, self.grace_s, self.idle_s = app, limit, min_rate, grace_s, idle_s

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        for name, value in scope.get("headers", ()):
            if name == b"content-length" and value.isdigit() and int(value) > self.limit:
                return await _send_error(send, 413, _TOO_LARGE)
        # Read the whole body first (at most the limit), so that a refusal is a clean answer that closes the
        # connection, and the app itself never waits on a slow client.
        chunks: list[bytes] = []
        seen = 0
        started = time.monotonic()
        while True:
            try:
                message = await asyncio.wait_for(receive(), self.idle_s)
            except TimeoutError:
                return await _send_error(send, 408, _TOO_SLOW)
            if message["type"] == "http.disconnect":
                return None
            chunk = message.get("body", b"")
            seen += len(chunk)
            if seen > self.limit:
                return await _send_error(send, 413, _TOO_LARGE)
            chunks.append(chunk)
            if not message.get("more_body"):
                break
            elapsed = time.monotonic() - started
            if elapsed > self.grace_s and seen < self.min_rate * elapsed:
                return await _send_error(send, 408, _TOO_SLOW)
        body = b"".join(chunks)
        replayed = False

        async def replay():
            nonlocal replayed
            if not replayed:
                replayed = True
                return {"type": "http.request", "body": body, "more_body": False}
            return await receive()

        return await self.app(scope, replay, send)


_TOO_LARGE = "the upload is larger than 20 MB; choose a smaller file"
_TOO_SLOW = "the upload arrived too slowly and was stopped; try again"


async def _send_error(send, status: int, message: str) -> None:
    body = json.dumps({"error": message}).encode()
    headers = [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode()),
               (b"connection", b"close")]
    headers += [(k.lower().encode(), v.encode()) for k, v in SECURITY_HEADERS.items()]
    await send({"type": "http.response.start", "status": status, "headers": headers})
    await send({"type": "http.response.body", "body": body})


def create_app(max_sessions: int = 8, idle_s: float = 30 * 60) -> FastAPI:
    """The FastAPI application: the page, its static files and the JSON API under ``/api``."""
    app = FastAPI(title="Image Talk", docs_url=None, redoc_url=None, openapi_url=None)
    store = SessionStore(max_sessions=max_sessions, idle_s=idle_s)
    app.state.sessions = store

    @app.middleware("http")
    async def security_headers(request: Request, call_next):
        response = await call_next(request)
        for key, value in SECURITY_HEADERS.items():
            response.headers.setdefault(key, value)
        if request.url.path.startswith("/api/"):
            response.headers.setdefault("Cache-Control", "no-store")
        return response

    def error(status: int, message: str) -> JSONResponse:
        return JSONResponse({"error": " ".join(str(message).split()) or "error"}, status_code=status)

    @app.exception_handler(WebError)
    async def web_error(_request, exc: WebError):
        return error(exc.status, str(exc))

    @app.exception_handler(ImageTalkError)
    async def imagetalk_error(_request, exc: ImageTalkError):
        return error(400, str(exc))

    @app.exception_handler(RequestValidationError)
    async def invalid(_request, exc: RequestValidationError):
        first = exc.errors()[0] if exc.errors() else {}
        where = ".".join(str(part) for part in first.get("loc", ())[1:] if isinstance(part, str)) or "request body"
        return error(422, f"bad {where}: {first.get('msg', 'invalid value')}")

    @app.exception_handler(StarletteHTTPException)
    async def http_error(_request, exc: StarletteHTTPException):
        return error(exc.status_code, exc.detail if isinstance(exc.detail, str) else "request failed")

    @app.exception_handler(Exception)
    async def crash(_request, exc: Exception):
        return error(500, f"internal error ({type(exc).__name__}); please report it")

    @app.middleware("http")
    async def still_in_use(request, call_next):
        # A session is busy, not idle, while a request on it runs (a long video render must not expire it).
        parts = request.url.path.split("/")
        session_id = parts[3] if len(parts) > 3 and parts[1:3] == ["api", "s"] else None
        if session_id is None:
            return await call_next(request)
        store.begin(session_id)
        try:
            return await call_next(request)
        finally:
            store.end(session_id)

    def session_of(session_id: str) -> Session:
        session = store.get(session_id)
        if session is None:
            raise WebError(404, "this face's session has expired or is unknown; choose the image again")
        return session

    def speaking(session_id: str, request: SpeakRequest) -> tuple[Session, pipeline.Settings]:
        """The session and settings of a request to speak, refused if there is nothing to say."""
        session = session_of(session_id)
        if not request.text.strip():
            raise WebError(400, "type some Chinese text first")
        return session, _settings(request)

    @app.get("/", include_in_schema=False)
    def index():
        return FileResponse(STATIC / "index.html", media_type="text/html")

    @app.get("/favicon.ico", include_in_schema=False)
    def favicon():
        return Response(status_code=204)

    app.mount("/static", StaticFiles(directory=STATIC), name="static")

    @app.get("/api/ping")
    def ping():
        return {"ok": True}

    @app.get("/api/info")
    def info():
        generic = _generic()
        return {"voices": ["neural", "espeak"], "sample_rates": dict(_SAMPLE_RATES),
                "emotions": list(pipeline.EMOTIONS), "coarticulation": ["continuous", "neutral"], "fps": FPS,
                "max_text": MAX_TEXT_CHARS, "max_upload": MAX_UPLOAD_BYTES, "triangles": generic.triangles.tolist(),
                "groups": {name: list(ids) for name, ids in generic.groups.items()},
                "movable": (generic.roles == "face").tolist()}

    @app.post("/api/face")
    def upload_face(file: Annotated[UploadFile, File()]):
        face = _decode_face(_read_limited(file, MAX_UPLOAD_BYTES, "image"))
        session = store.create(face, _png(face.image))
        height, width = face.image.shape[:2]
        return {"session": session.id, "width": width, "height": height, "mask": _mask_json(session),
                "expressions": _expression_names(session)}

    @app.get("/api/s/{session_id}/image.png")
    def image(session_id: str):
        return Response(session_of(session_id).image_png, media_type="image/png")

    @app.post("/api/s/{session_id}/speak")
    def speak(session_id: str, request: SpeakRequest):
        started = time.perf_counter()
        session, settings = speaking(session_id, request)
        with _SPEECH_LOCK:
            raw = pipeline.speak(request.text, settings.voice, settings.rate)
        _SAMPLE_RATES[request.voice] = raw.sample_rate
        voiced = time.perf_counter()
        speech = pipeline.pad_speech(raw, pipeline.lead_for(raw, settings, LEAD_S), TAIL_S)
        timeline = pipeline.animate(speech, settings, secrets.randbelow(2**31))
        with session.lock:
            stream = _stream(session, _view(session, request), speech, timeline)
            key = secrets.token_urlsafe(8)
            session.remember(key, Utterance(speech, timeline, settings))
        audio = wav_bytes(speech.audio, speech.sample_rate)
        return _json({"utt": key, "duration": speech.duration_s, "fps": FPS, "voice": speech.voice,
                "stream": _b64(stream), "stream_bytes": len(stream), "audio": _b64(audio),
                "syllables": [{"text": s.text, "spoken": s.spoken, "start": s.start_s, "end": s.end_s}
                              for s in timeline.syllables],
                "server_ms": {"voice": round((voiced - started) * 1000, 1),
                              "total": round((time.perf_counter() - started) * 1000, 1)}})

    def begin_utterance(session: Session, request: StreamRequest, settings: pipeline.Settings,
                        started: float) -> tuple[StreamedUtterance, dict[str, Any]]:
        """An utterance and its first part (raises the voice's or the text's error, as a 4xx answer)."""
        with session.lock:
            view = _view(session, request)
        with _SPEECH_LOCK:  # the text is read, and the voice loaded if need be, before anything is sent
            parts = (_whole(request.text, settings) if request.whole
                     else pipeline.speak_stream(request.text, settings.voice, settings.rate))

        def touch() -> None:  # a long utterance keeps its session alive while it is being made
            session.last_used = time.monotonic()

        utterance = StreamedUtterance(parts, view, settings, secrets.randbelow(2**31), LEAD_S, TAIL_S,
                                      _SPEECH_LOCK, started, on_part=touch)
        first = utterance.first()
        _SAMPLE_RATES[request.voice] = first["sample_rate"]
        return utterance, first

    def take_prepared(session: Session, request: StreamRequest) -> _Prepared | None:
        """The prepared first part for exactly this request and the face as it is now, if there is one."""
        with session.lock:
            prepared = session.prepared
            if prepared is None or prepared.request != request or request.fresh:
                return None
            session.prepared = None  # used once: the utterance goes on from where it is
            if not prepared.matches(session, request):
                return None
        if not prepared.ready.wait(PREPARE_WAIT_S) or prepared.first is None:
            return None  # still being made by a stalled request, or it failed: make it afresh
        if time.monotonic() - prepared.made_at > PREPARED_S:
            return None
        return prepared

    @app.post("/api/s/{session_id}/speak/prepare", status_code=204)
    def prepare(session_id: str, request: StreamRequest):
        """Make the first part of the text typed so far, so that Speak can answer at once.

        The page calls this when the text or a setting changes and the typing pauses. Nothing is sent
        back; a later ``/speak/stream`` with the same body, on the same face, starts from this part.
        """
        session, settings = speaking(session_id, request)
        prepared = _Prepared(request, session.face, _own_expressions(session, request))
        with session.lock:
            if session.prepared is not None and not session.prepared.ready.is_set():
                # The page sends one at a time; more would only queue on the voice, delaying everyone's Speak.
                raise WebError(429, "a first part is already being made for this face; send the next when it is done")
            session.prepared = prepared  # a newer text replaces an older one
        try:
            prepared.utterance, prepared.first = begin_utterance(session, request, settings, time.perf_counter())
            prepared.made_at = time.monotonic()
        except ImageTalkError:
            pass  # Speak will make it again and show the error
        finally:
            prepared.ready.set()
        return Response(status_code=204)

    @app.post("/api/s/{session_id}/speak/stream")
    def speak_stream(session_id: str, request: StreamRequest):
        started = time.perf_counter()
        session, settings = speaking(session_id, request)
        prepared = take_prepared(session, request)
        if prepared is not None:
            utterance, first = prepared.utterance, prepared.first
            utterance.hand_over(started)
            first = {**first, "prepared": True, "server_ms": round((time.perf_counter() - started) * 1000, 1)}
        else:
            # Errors before the first part are ordinary JSON errors with a 4xx status.
            utterance, first = begin_utterance(session, request, settings, started)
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

    @app.post("/api/s/{session_id}/idle")
    def idle(session_id: str, request: Life):
        session = session_of(session_id)
        settings = _settings(request)
        timeline = pipeline.idle_timeline(IDLE_S, settings, secrets.randbelow(2**31))
        silence = pipeline.Speech(np.zeros(round(IDLE_S * 8000), np.float32), 8000, (), (), "none")
        with session.lock:
            stream = _stream(session, _view(session, request), silence, timeline)
        return _json({"duration": IDLE_S, "fps": FPS, "stream": _b64(stream), "stream_bytes": len(stream)})

    @app.post("/api/s/{session_id}/video")
    def video(session_id: str, request: VideoRequest):
        session = session_of(session_id)
        utterance = session.utterances.get(request.utt)
        if utterance is None:
            raise WebError(404, "that utterance is no longer kept; press Speak again, then download")
        with tempfile.TemporaryDirectory(prefix="imagetalk-web-") as folder:
            path = Path(folder) / "talk.mp4"
            pipeline.video_of(session.face, utterance.speech, utterance.timeline, utterance.settings).save(path)
            data = path.read_bytes()
        return Response(data, media_type="video/mp4",
                        headers={"Content-Disposition": 'attachment; filename="imagetalk.mp4"'})

    # ------------------------------------------------------------------ mask editor (paper §5.2, Figure 7)

    @app.get("/api/s/{session_id}/mask")
    def mask(session_id: str):
        return _mask_json(session_of(session_id))

    @app.post("/api/s/{session_id}/mask/drag")
    def drag(session_id: str, request: DragRequest):
        session = session_of(session_id)
        generic = _generic()
        if request.index >= len(generic.vertices) or generic.roles[request.index] != "face":
            raise WebError(400, f"vertex {request.index} is not a face vertex; only face vertices can be dragged")
        with session.lock:
            moved = drag_fitted(session.face.mask, generic, request.index, (request.x, request.y), request.force)
            if request.commit:
                width, height = moved.image_size_px
                before = _folded(session.face.mask.vertices_px, moved.triangles, width * height)
                if (_folded(moved.vertices_px, moved.triangles, width * height) & ~before).any():
                    raise WebError(400, "that drag folds triangles over each other; drag less far, or turn on "
                                   "drag with force")
                session.set_mask(moved)
                return _mask_json(session)
        return {"vertices": np.round(moved.vertices_px, 3).tolist(), "preview": True}

    @app.post("/api/s/{session_id}/mask/box")
    def box(session_id: str, request: BoxRequest):
        session = session_of(session_id)
        with session.lock:
            moved = move_box(session.face.mask, (request.x, request.y, request.w, request.h))
            if request.commit:
                session.set_mask(moved)
                return _mask_json(session)
        return {"vertices": np.round(moved.vertices_px, 3).tolist(), "box": list(fitted_box(moved)), "preview": True}

    @app.post("/api/s/{session_id}/mask/undo")
    def undo(session_id: str):
        session = session_of(session_id)
        with session.lock:
            if not session.undo():
                raise WebError(400, "nothing to undo")
            return _mask_json(session)

    @app.post("/api/s/{session_id}/mask/reset")
    def reset(session_id: str):
        session = session_of(session_id)
        with session.lock:
            session.set_mask(session.auto_mask)
            return _mask_json(session)

    @app.get("/api/s/{session_id}/mask.json")
    def save_mask_file(session_id: str):
        session = session_of(session_id)
        with tempfile.TemporaryDirectory(prefix="imagetalk-web-") as folder:
            path = Path(folder) / "face.mask.json"
            pipeline.save_mask(session.face, path)
            data = path.read_bytes()
        return Response(data, media_type="application/json",
                        headers={"Content-Disposition": 'attachment; filename="face.mask.json"'})

    @app.post("/api/s/{session_id}/mask.json")
    def load_mask_file(session_id: str, file: Annotated[UploadFile, File()]):
        session = session_of(session_id)
        data = _read_limited(file, MAX_MASK_BYTES, "mask file")
        with tempfile.TemporaryDirectory(prefix="imagetalk-web-") as folder:
            path = Path(folder) / "mask.json"
            path.write_bytes(data)
            try:
                face = pipeline.fit_face(session.face.image, "the image", mask_path=path)
            except MaskFileError as error:
                raise WebError(400, str(error).replace(repr(str(path)), "the uploaded mask")
                               .replace(str(path), "the uploaded mask")) from None
        with session.lock:
            session.set_mask(face.mask)
            return _mask_json(session)

    # ------------------------------------------------------------------ expression editor (paper §2.1)

    @app.get("/api/s/{session_id}/expression/{name}")
    def expression(session_id: str, name: str):
        session = session_of(session_id)
        with session.lock:
            pose = _expression_pose(session, name)
        return {"name": name, "vertices": np.round(pose, 3).tolist(), "edited": name in session.user_expressions}

    @app.post("/api/s/{session_id}/expression/{name}")
    def save_expression(session_id: str, name: str, request: ExpressionRequest):
        session = session_of(session_id)
        with session.lock:
            shown = _expression_pose(session, name)
            edited = np.asarray(request.vertices, dtype=np.float64)
            if edited.shape != shown.shape:
                raise WebError(400, f"the expression needs {len(shown)} vertices, got {len(edited)}")
            generic = _generic()
            fixed = generic.roles != "face"
            edited[fixed] = shown[fixed]
            mask = session.face.mask
            width, height = mask.image_size_px
            size_px = np.array([mask.size_norm[0] * width, mask.size_norm[1] * height])
            # The inverse of the pipeline's expression_to_image: pixels back to mask coordinates.
            delta = ((edited - shown) @ _rotation(mask.angle_rad)) / size_px
            # Vertices the user did not move (beyond the page's rounding) keep their offsets exactly.
            delta[np.abs(edited - shown).max(axis=1) < 0.01] = 0.0
            base = _view(session).poser.pool.offsets[name]
            session.user_expressions[name] = np.asarray(base, dtype=np.float64) + delta
            session._view = None
            pose = _expression_pose(session, name)
        return {"name": name, "vertices": np.round(pose, 3).tolist(), "edited": True,
                "pool": sorted(session.user_expressions)}

    @app.delete("/api/s/{session_id}/expression/{name}")
    def forget_expression(session_id: str, name: str):
        session = session_of(session_id)
        with session.lock:
            session.user_expressions.pop(name, None)
        return {"pool": sorted(session.user_expressions)}

    @app.get("/api/s/{session_id}/pool.json")
    def pool_file(session_id: str):
        session = session_of(session_id)
        if not session.user_expressions:
            raise WebError(400, "no edited expressions yet; edit a key frame and press Save expression")
        payload = {"format": "imagetalk.expressions", "version": 1,
                   "provenance": "edited in the Image Talk web app (imagetalk serve)",
                   "vertex_count": len(_generic().vertices),
                   "expressions": {name: np.round(offsets, 6).tolist()
                                   for name, offsets in session.user_expressions.items()}}
        return JSONResponse(payload, headers={"Content-Disposition": 'attachment; filename="my_expressions.json"'})

    app.add_middleware(_BodyLimit, limit=MAX_UPLOAD_BYTES + 64 * 1024)
    return app


def warm_up(voices: tuple[str, ...] = ("espeak", "neural")) -> None:
    """Load the voices before the first request (each takes a second or more to load)."""
    for voice in voices:
        try:
            with _SPEECH_LOCK:
                _SAMPLE_RATES[voice] = pipeline.speak("你好", voice).sample_rate
        except ImageTalkError:
            pass


def serve(host: str = "127.0.0.1", port: int = 8000) -> None:
    """Run the web app until interrupted; binds to this machine only unless ``host`` says otherwise."""
    import socket

    import uvicorn

    if not 0 < int(port) < 65536:
        raise SettingsError(f"--port {port} is out of range; use 1 to 65535 (8000 is usual)")
    try:
        with socket.create_server((host, int(port))):
            pass
    except OSError as error:
        reason = os.strerror(error.errno) if error.errno else str(error)
        raise SettingsError(f"cannot listen on {host}:{port} ({reason}); choose another --port or --host") from None
    threading.Thread(target=warm_up, daemon=True).start()
    print(f"Image Talk: open http://{host}:{port}/ in a browser (Ctrl+C stops)")
    uvicorn.run(create_app(), host=host, port=port, log_level="warning")
