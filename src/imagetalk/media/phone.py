"""Phone photos: HEIC/HEIF (iPhones, many Android phones) and AVIF.

OpenCV reads neither. They are decoded through Pillow (AVIF, built in since Pillow 11.3) and pillow-heif
(HEIC, libheif with libde265), both in the ``heic`` extra: ``pip install 'imagetalk[heic]'``. The format is
told by the file's first box (ISO BMFF ``ftyp`` and its brands), never by its name, so a photo renamed
``.jpg`` by a messenger app still opens, and a missing extra is named instead of a vague "cannot decode".

HEIF keeps the orientation in ``irot``/``imir`` boxes, which libheif applies on decoding; AVIF and any EXIF
orientation left over are applied by :func:`PIL.ImageOps.exif_transpose`. Pillow is imported only here,
and only when such a file is opened.
"""

from __future__ import annotations

import io
import warnings

import numpy as np

from imagetalk.errors import ImageInputError

__all__ = ["EXTRA", "phone_format", "decode_phone_photo"]

#: What to install to read HEIC and AVIF files.
EXTRA = "pip install 'imagetalk[heic]'"

# Brands of the ftyp box (ISO/IEC 23008-12 and the AVIF specification); video brands (isom, mp42, qt) are
# not among them, so an MP4 or a MOV is never taken for a photo.
_HEVC_BRANDS = {b"heic", b"heix", b"heim", b"heis", b"hevc", b"hevx"}
_HEIF_BRANDS = {b"mif1", b"msf1"}
_AVIF_BRANDS = {b"avif", b"avis"}
_FIX = "save it again as JPEG or PNG, or give another photo"


def phone_format(data: bytes) -> str | None:
    """``"HEIC"`` or ``"AVIF"`` if the bytes begin with an image ``ftyp`` box, else None.

    >>> phone_format(b"\\0\\0\\0\\x18ftypheic\\0\\0\\0\\0mif1heic")
    'HEIC'
    >>> phone_format(b"\\0\\0\\0\\x1cftypmif1\\0\\0\\0\\0mif1avifmiaf") # a generic HEIF major brand, AVIF inside
    'AVIF'
    >>> phone_format(b"\\0\\0\\0\\x18ftypisom\\0\\0\\0\\0isomavc1") is None  # an MP4
    True
    """
    if len(data) < 12 or data[4:8] != b"ftyp":
        return None
    end = min(max(int.from_bytes(data[:4], "big"), 16), len(data), 1024)
    major = data[8:12]
    brands = {major} | {data[start:start + 4] for start in range(16, end - 3, 4)}
    # The major brand decides; a generic one (mif1, msf1: "some HEIF") leaves it to the compatible brands.
    if major in _AVIF_BRANDS:
        return "AVIF"
    if major in _HEVC_BRANDS:
        return "HEIC"
    if brands & _AVIF_BRANDS:
        return "AVIF"
    return "HEIC" if brands & (_HEVC_BRANDS | _HEIF_BRANDS) else None


def _missing(kind: str, name: str) -> ImageInputError:
    article = "an" if kind == "AVIF" else "a"
    return ImageInputError(f"{name!r} is {article} {kind} image; install the phone-photo extra: {EXTRA}")


def _pillow(kind: str, name: str):
    """Pillow's ``Image`` and ``ImageOps`` with a decoder for ``kind`` registered, or the extra's message."""
    try:
        from PIL import Image, ImageOps, features
    except ImportError:
        raise _missing(kind, name) from None
    if kind == "HEIC":
        try:
            import pillow_heif
        except ImportError:
            raise _missing(kind, name) from None
        pillow_heif.register_heif_opener()  # idempotent
    elif not features.check("avif"):
        raise _missing(kind, name)
    return Image, ImageOps


def _to_opencv_order(picture) -> np.ndarray:
    """A decoded Pillow picture as OpenCV would give it: 8-bit BGR, or BGRA when it has transparency."""
    has_alpha = "A" in picture.getbands() or "transparency" in picture.info
    pixels = np.asarray(picture.convert("RGBA" if has_alpha else "RGB"))
    return np.ascontiguousarray(pixels[:, :, [2, 1, 0, 3] if has_alpha else [2, 1, 0]])


def decode_phone_photo(data: bytes, kind: str, name: str) -> np.ndarray:
    """Decode a HEIC or AVIF file's primary image, upright.

    Parameters
    ----------
    data : bytes
        The whole file.
    kind : str
        ``"HEIC"`` or ``"AVIF"``, from :func:`phone_format`.
    name : str
        The file's name, for messages.

    Returns
    -------
    (H, W, 3) or (H, W, 4) uint8 array
        BGR or BGRA, as OpenCV decodes (for ``to_rgb8``).

    Raises
    ------
    ImageInputError
        If the extra is not installed, or the file is damaged.
    """
    image_module, image_ops = _pillow(kind, name)
    try:
        with warnings.catch_warnings():
            # A 100-megapixel photo is shrunk afterwards: Pillow's size warning would only add a line.
            warnings.simplefilter("ignore", image_module.DecompressionBombWarning)
            with image_module.open(io.BytesIO(data)) as picture:
                picture.load()
                return _to_opencv_order(image_ops.exif_transpose(picture))
    except image_module.DecompressionBombError:
        raise ImageInputError(f"{name!r} is a {kind} image too large to decode safely; {_FIX}") from None
    except (OSError, ValueError, SyntaxError, RuntimeError, EOFError) as error:
        reason = (str(error).strip().splitlines() or [type(error).__name__])[0]
        if reason.startswith("cannot identify image file"):
            reason = "not a picture the decoder recognises"
        raise ImageInputError(f"{name!r} is a damaged {kind} image ({reason}); {_FIX}") from None
