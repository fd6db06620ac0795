"""The mask editor (paper §5.2, Figure 7): drag a vertex, move the box, undo, reset, mask files.

A move is a preview computed from the committed mask; the release commits it (a drag from start to end,
as in Figure 7), and only a commit goes on the undo stack.
"""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Annotated, Any

import numpy as np
from fastapi import APIRouter, File, Response, UploadFile

from imagetalk import pipeline
from imagetalk.errors import MaskFileError
from imagetalk.settings import FRAMINGS
from imagetalk.web.models import BoxRequest, DragRequest, IrisRequest
from imagetalk.web.sessions import Session
from imagetalk.web.state import SessionDep, StateDep, WebError, generic_mask
from imagetalk.web.uploads import read_limited, without_path

__all__ = ["router", "mask_json"]

router = APIRouter(prefix="/api/s/{session_id}")


def mask_json(session: Session) -> dict[str, Any]:
    """The session's current mask as the page holds it: vertices and face box in pixels, angle, undo depth, and
    the crop of each framing (``frames``, ``[x0, y0, x1, y1]`` in pixels, as ``--frame`` crops a video) with the
    one chosen by default (``frame``), and the mouth interior and the eyes as the video paints them (``mouth``,
    :func:`imagetalk.pipeline.mouth_parameters`; ``eyes``, :func:`imagetalk.pipeline.eye_parameters`, right
    then left), so the page's shaders never derive a colour themselves; ``irises``: each eye's ``[x, y, r]``
    (image pixels) or null; ``head``: the face's depth for the page's depth test
    (:meth:`imagetalk.pipeline.FaceView.depth_parameters`)."""
    face = session.face
    mask = face.mask
    return {"vertices": np.round(mask.vertices_px, 3).tolist(),
            "box": [round(v, 3) for v in pipeline.box_of(face)],
            "angle": mask.angle_rad, "source": mask.source, "undo": len(session.history),
            "frames": {name: list(pipeline.frame_box(face, name)) for name in FRAMINGS},
            "frame": pipeline.default_framing(face), "mouth": pipeline.mouth_parameters(face),
            "eyes": pipeline.eye_parameters(face), "irises": _irises(face),
            "head": session.view.depth_parameters()}


def _irises(face) -> list[list[float] | None]:
    irises = list(face.mask.irises) + [None] * (2 - len(face.mask.irises))
    return [None if iris is None else [round(iris.centre_px[0], 3), round(iris.centre_px[1], 3),
                                       round(iris.radius_px, 3)] for iris in irises[:2]]


@router.get("/mask")
def mask(session: SessionDep):
    """The current mask."""
    return mask_json(session)


@router.post("/mask/drag")
def drag(session: SessionDep, request: DragRequest):
    """Drag one face vertex: a preview, or on ``commit`` the new mask (refused if it would fold triangles)."""
    generic = generic_mask()
    if request.index >= len(generic.vertices) or generic.roles[request.index] != "face":
        raise WebError(400, f"vertex {request.index} is not a face vertex; only face vertices can be dragged")
    with session.lock:
        moved = pipeline.drag_mask(session.face, request.index, (request.x, request.y), request.force)
        if request.commit:
            # Only new folds are refused: a fold the mask had before (loaded from a file) must not block edits.
            if (pipeline.mask_folds(moved) & ~pipeline.mask_folds(session.face)).any():
                raise WebError(400, "that drag folds triangles over each other; drag less far, or turn on "
                               "drag with force")
            session.set_mask(moved.mask)
            return mask_json(session)
    return {"vertices": np.round(moved.mask.vertices_px, 3).tolist(), "preview": True}


@router.post("/mask/iris")
def iris(session: SessionDep, request: IrisRequest):
    """Move (and resize) one eye's iris: a preview, or on ``commit`` the new mask (the iris then comes from the
    user, ``source: "file"``, and is saved with the mask file)."""
    with session.lock:
        irises = list(session.face.mask.irises) + [None] * 2
        old = irises[request.eye]
        radius = request.r if request.r is not None else (old.radius_px if old is not None else None)
        if radius is None:
            raise WebError(400, "this eye has no iris yet; give its radius r (image pixels)")
        moved = pipeline.move_iris(session.face, request.eye, (request.x, request.y), radius)
        if request.commit:
            session.set_mask(moved.mask)
            return mask_json(session)
    return {"irises": _irises(moved), "preview": True}


@router.post("/mask/box")
def box(session: SessionDep, request: BoxRequest):
    """Move and resize the face box: a preview, or on ``commit`` the new mask."""
    with session.lock:
        moved = pipeline.move_mask_box(session.face, (request.x, request.y, request.w, request.h))
        if request.commit:
            session.set_mask(moved.mask)
            return mask_json(session)
    return {"vertices": np.round(moved.mask.vertices_px, 3).tolist(), "box": list(pipeline.box_of(moved)),
            "preview": True}


@router.post("/mask/undo")
def undo(session: SessionDep):
    """The mask before the last committed change."""
    with session.lock:
        if not session.undo():
            raise WebError(400, "nothing to undo")
        return mask_json(session)


@router.post("/mask/reset")
def reset(session: SessionDep):
    """Back to the automatic fit (itself undoable)."""
    with session.lock:
        session.set_mask(session.auto_mask)
        return mask_json(session)


@router.get("/mask.json")
def save_mask_file(session: SessionDep):
    """The mask file (``save_fitted_mask``'s format, for ``imagetalk say --mask``) as a download."""
    with tempfile.TemporaryDirectory(prefix="imagetalk-web-") as folder:
        path = Path(folder) / "face.mask.json"
        pipeline.save_mask(session.face, path)
        data = path.read_bytes()
    return Response(data, media_type="application/json",
                    headers={"Content-Disposition": 'attachment; filename="face.mask.json"'})


@router.post("/mask.json")
def load_mask_file(session: SessionDep, state: StateDep, file: Annotated[UploadFile, File()]):
    """Load a mask file onto this face, checked by the pipeline's loader."""
    data = read_limited(file, state.settings.max_mask_bytes, "mask file")
    with tempfile.TemporaryDirectory(prefix="imagetalk-web-") as folder:
        path = Path(folder) / "mask.json"
        path.write_bytes(data)
        try:
            face = pipeline.fit_face(session.face.image, "the image", mask_path=path)
        except MaskFileError as error:
            raise WebError(400, without_path(str(error), path, "the uploaded mask")) from None
    with session.lock:
        session.set_mask(face.mask)
        return mask_json(session)
