"""Files the page sends (a face picture, a mask file) and the picture sent back, checked at the edge."""

from __future__ import annotations

import tempfile
from pathlib import Path

import cv2
import numpy as np
from fastapi import UploadFile

from imagetalk import pipeline
from imagetalk.errors import ImageTalkError
from imagetalk.web.codec import sniff_image
from imagetalk.web.state import WebError

__all__ = ["read_limited", "upload_name", "decode_face", "face_boxes", "png", "without_path"]


def read_limited(upload: UploadFile, limit: int, what: str) -> bytes:
    """The upload's bytes; 413 if over ``limit`` bytes, 400 if empty (``what`` names it in the message)."""
    data = upload.file.read(limit + 1)
    if len(data) > limit:
        raise WebError(413, f"the {what} is larger than {limit // (1024 * 1024)} MB; choose a smaller file")
    if not data:
        raise WebError(400, f"the {what} is empty; choose another file")
    return data


def upload_name(filename: str | None, fallback: str, longest: int = 80) -> str:
    """A safe file name for an upload inside its own temporary folder: the browser's name without any folder,
    control character or leading dot, at most ``longest`` characters (its suffix kept, which tells the
    decoder little but the user what was meant); ``fallback`` if nothing is left."""
    name = (filename or "").replace("\\", "/").rsplit("/", 1)[-1]
    name = "".join(char for char in name if char.isprintable()).strip().lstrip(".")
    if len(name) > longest:
        stem, dot, suffix = name.rpartition(".")
        suffix = suffix[:10] if dot else ""
        name = (stem if dot else name)[:longest - len(suffix) - 1] + ("." + suffix if suffix else "")
    return name or fallback


def without_path(message: str, path: Path, name: str) -> str:
    """``message`` with the temporary ``path`` replaced by ``name``: error messages never show server paths."""
    return message.replace(repr(str(path)), name).replace(str(path), name)


def decode_face(data: bytes, max_side: int) -> tuple[pipeline.Face, list[dict]]:
    """The uploaded picture, recognized by its content, decoded and fitted with the Talk Mask (its largest
    face), and every face found in it (see :func:`face_boxes`).

    Raises
    ------
    WebError
        415 for what is not an image; 413 for a side over ``max_side`` pixels (read from the header
        before decoding, so a small file claiming a huge picture allocates nothing); 400 for a picture
        that cannot be read or holds no face.
    """
    kind, size = sniff_image(data)
    # A phone photo's size is only known once it is decoded; it is checked below.
    kind = kind or (pipeline.phone_photo_kind(data) or "").lower()
    if not kind:
        raise WebError(415, "that file is not a PNG, JPEG, WebP, GIF, BMP, HEIC or AVIF image; choose a photo or "
                       "drawing of a face")
    if size is not None and max(size) > max_side:
        raise WebError(413, f"the image is {size[0]}x{size[1]} pixels; the limit is {max_side} pixels a side")
    with tempfile.TemporaryDirectory(prefix="imagetalk-web-") as folder:
        path = Path(folder) / f"upload.{kind}"
        path.write_bytes(data)
        try:
            image, _ = pipeline.read_face(path)
            if max(image.shape[:2]) > max_side:
                raise WebError(413, f"the image is {image.shape[1]}x{image.shape[0]} pixels; the limit is "
                               f"{max_side} pixels a side")
            faces = pipeline.list_faces(image, "the uploaded image")
            return pipeline.fit_face(image, "the uploaded image", faces=faces), face_boxes(faces)
        except ImageTalkError as error:
            raise WebError(400, without_path(str(error), path, "the uploaded image")) from None


def face_boxes(faces) -> list[dict]:
    """The faces of ``pipeline.list_faces`` as the page draws them: ``{"index", "box": [x, y, w, h], "score"}``."""
    return [{"index": i, "box": [round(v, 1) for v in face.box_px], "score": round(face.score, 3)}
            for i, face in enumerate(faces)]


def png(image: np.ndarray) -> bytes:
    """An RGB image as PNG bytes, at the quickest compression (made and sent once per face)."""
    ok, encoded = cv2.imencode(".png", cv2.cvtColor(image, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_PNG_COMPRESSION, 1])
    if not ok:
        raise WebError(500, "the image could not be encoded for the page")
    return encoded.tobytes()
