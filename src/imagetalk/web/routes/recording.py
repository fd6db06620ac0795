"""The user's own recording spoken by the face: ``POST /api/s/{id}/speak/recording`` (issue 20; docs/web.md).

The page sends the recording (a form's ``file``) and how to animate it (``request``: a
:class:`~imagetalk.web.models.RecordingRequest` as JSON, its ``text`` the transcript or empty). The server
keeps the upload in a temporary folder only while it reads it, finds each syllable in it
(:func:`imagetalk.recorded.recorded_speech`: aligned to the transcript, or recognised first), and answers
exactly as ``/speak`` does: NDJSON, the recording's own samples and the vertex stream, on one clock
(:mod:`imagetalk.web.streaming`). The whole recording is one part, since it exists before anything is sent.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path
from typing import Annotated, Any

from fastapi import APIRouter, File, Form, UploadFile
from fastapi.exceptions import RequestValidationError
from pydantic import ValidationError

from imagetalk import pipeline, recorded
from imagetalk.errors import ImageTalkError
from imagetalk.types import Speech
from imagetalk.web.models import RecordingRequest, to_settings
from imagetalk.web.routes.speak import streamed_answer
from imagetalk.web.sessions import Session
from imagetalk.web.state import AppState, SessionDep, StateDep, WebError
from imagetalk.web.streaming import StreamedUtterance
from imagetalk.web.uploads import read_limited, upload_name, without_path

__all__ = ["router", "parse_request"]

router = APIRouter(prefix="/api/s/{session_id}")


def parse_request(body: str) -> RecordingRequest:
    """The form's ``request`` field; a bad one is answered 422 in one line, as a bad JSON body is."""
    try:
        return RecordingRequest.model_validate_json(body)
    except ValidationError as error:
        # The app's handler names the field after the first part of its location, as FastAPI's "body".
        raise RequestValidationError([{**e, "loc": ("body", *e["loc"])} for e in error.errors()]) from None


def _for_the_page(message: str, folder: Path) -> str:
    # The reader's hints name the CLI's option; on the page the transcript is the text box.
    return without_path(message, folder, "the upload").replace("--text", "the text box")


def _speech_of(state: AppState, data: bytes, name: str, text: str) -> tuple[Speech, float]:
    """The recording's speech and the transcript's match; the temporary file is gone when this returns."""
    with tempfile.TemporaryDirectory(prefix="imagetalk-web-") as folder:
        path = Path(folder) / name
        path.write_bytes(data)
        try:
            # The reading voice (and the recogniser) are the process's voices: one piece of speech at a time.
            with state.voice_lock:
                return recorded.recorded_speech(path, text or None, recorded.READING_VOICE,
                                                max_s=state.settings.max_recording_s)
        except ImageTalkError as error:
            raise WebError(400, _for_the_page(str(error), Path(folder))) from None


def _begin(state: AppState, session: Session, request: RecordingRequest, settings: pipeline.Settings,
           speech: Speech, started: float) -> tuple[StreamedUtterance, dict[str, Any]]:
    with session.lock:
        view = session.posing_view(request.my_expressions)

    def touch() -> None:
        session.last_used = time.monotonic()

    utterance = StreamedUtterance(iter([speech]), view, settings, state.seed(), state.settings.lead_s,
                                  state.settings.tail_s, state.voice_lock, started, on_part=touch)
    return utterance, utterance.first()


@router.post("/speak/recording")
def speak_recording(session: SessionDep, state: StateDep, file: Annotated[UploadFile, File()],
                    request: Annotated[str, Form()] = "{}"):
    """Speak the uploaded recording: NDJSON as ``/speak``, its first line also holding ``recording``: the
    transcript's ``match`` and, if there was none, the words ``heard``."""
    started = time.perf_counter()
    asked = parse_request(request)
    settings = to_settings(asked, state.settings.fps)  # a bad setting is refused before the slow work
    data = read_limited(file, state.settings.max_upload_bytes, "recording")
    speech, match = _speech_of(state, data, upload_name(file.filename, "recording"), asked.text)
    utterance, first = _begin(state, session, asked, settings, speech, started)
    heard = None if asked.text.strip() else recorded.transcript_of(speech)
    first["recording"] = {"match": round(match, 3), "heard": heard}
    return streamed_answer(session, utterance, first, settings)
