"""What the page asks for first: a ping, what the server offers (``/api/info``), the face upload and its picture."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, File, Response, UploadFile

from imagetalk import pipeline
from imagetalk.errors import ImageTalkError
from imagetalk.types import GAZE_MAX_DEG
from imagetalk.web.models import CHOICES, MAX_TEXT_CHARS, FaceRequest
from imagetalk.web.routes.expressions import expression_names
from imagetalk.web.routes.mask import mask_json
from imagetalk.web.state import SessionDep, StateDep, WebError, generic_mask
from imagetalk.web.uploads import decode_face, png, read_limited

__all__ = ["router"]

router = APIRouter(prefix="/api")

#: What the expression editor's gaze sliders mean (their ranges are ``GAZE_MAX_DEG``).
_GAZE_HELP = ("where the key frame turns the eyes, degrees towards the image's right (negative: its left)",
              "where the key frame turns the eyes, degrees up (negative: down)")


@router.get("/ping")
def ping():
    """Nothing: the floor of a round trip."""
    return {"ok": True}


@router.get("/info")
def info(state: StateDep):
    """What the page needs before a face: voices, emotions, limits, the mask's triangles and groups, and the
    expression editor's jaw and lip parameters (``articulation``: each one's range and meaning) and its key-frame
    gaze (``gaze``: x and y, degrees)."""
    generic = generic_mask()
    return {"voices": list(CHOICES.voices), "voice_labels": dict(CHOICES.voice_labels),
            "voice_groups": [{"key": key, "title": title, "voices": list(names)}
                             for key, title, names in CHOICES.voice_groups],
            "voice_samples": dict(CHOICES.voice_samples),
            "sample_rates": dict(state.sample_rates),
            "emotions": list(pipeline.EMOTIONS), "coarticulation": list(CHOICES.coarticulation),
            "ranges": {name: {"default": r.default, "low": r.low, "high": r.high}
                       for name, r in CHOICES.ranges.items()},
            "fps": state.settings.fps, "max_text": MAX_TEXT_CHARS, "max_upload": state.settings.max_upload_bytes,
            "triangles": generic.triangles.tolist(),
            "groups": {name: list(ids) for name, ids in generic.groups.items()},
            "movable": (generic.roles == "face").tolist(),
            "articulation": {name: {"low": low, "high": high, "help": text}
                             for name, (low, high, text) in pipeline.ARTICULATION.items()},
            "gaze": {axis: {"low": -cap, "high": cap, "help": text}
                     for axis, cap, text in zip(("x", "y"), GAZE_MAX_DEG, _GAZE_HELP, strict=True)}}


@router.post("/face")
def upload_face(state: StateDep, file: Annotated[UploadFile, File()]):
    """A new session for the uploaded face: its size, the fitted mask (the largest face), the expressions to
    edit, and every face found (``faces``: index, box, score), to choose another with ``POST /s/{id}/face``."""
    limits = state.settings
    face, faces = decode_face(read_limited(file, limits.max_upload_bytes, "image"), limits.max_image_side)
    session = state.sessions.create(face, png(face.image))
    session.faces = faces
    height, width = face.image.shape[:2]
    return {"session": session.id, "width": width, "height": height, "mask": mask_json(session),
            "expressions": expression_names(session), "faces": session.faces}


@router.post("/s/{session_id}/face")
def choose_face(session: SessionDep, request: FaceRequest):
    """Fit the mask to another of the picture's faces (undoable; Reset then returns to this face's fit)."""
    if request.index >= len(session.faces):
        raise WebError(400, f"there is no face {request.index}: the picture has {len(session.faces)}")
    try:
        fitted = pipeline.fit_face(session.face.image, "the image", face_index=request.index)
    except ImageTalkError as error:
        raise WebError(400, str(error)) from None
    with session.lock:
        session.auto_mask = fitted.mask
        session.set_mask(fitted.mask)
        return {**mask_json(session), "face": request.index}


@router.get("/s/{session_id}/image.png")
def image(session: SessionDep):
    """The picture being animated (sent once per face)."""
    return Response(session.image_png, media_type="image/png")
