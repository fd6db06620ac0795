"""Bytes to text: UTF-8 first, then the Big-5 family used in Taiwan and Hong Kong."""

from __future__ import annotations

import codecs

from imagetalk.errors import SettingsError, TextInputError

__all__ = ["decode_text", "AUTO_ENCODINGS"]

#: Encodings tried in order when none is forced. Text in cp950 is (practically)
#: never valid UTF-8, so trying UTF-8 first is safe; cp950 is Microsoft's Big-5
#: (has the euro sign and 碁銹裏墻恒粧嫺 that plain ``big5`` lacks); big5hkscs adds
#: the Hong Kong characters.
AUTO_ENCODINGS = ("utf-8-sig", "cp950", "big5hkscs")


def _canonical(encoding: str) -> str:
    """Python's canonical codec name for ``encoding``; SettingsError if unknown."""
    try:
        name = codecs.lookup(encoding).name
    except (LookupError, TypeError, ValueError):
        raise SettingsError(
            f"unknown text encoding {encoding!r}; use e.g. --encoding utf-8, cp950 or big5hkscs"
        ) from None
    # A UTF-8 file may carry a BOM: never let it reach the text as U+FEFF.
    return "utf-8-sig" if name in ("utf-8", "utf_8") else name


def _describe(data: bytes, err: UnicodeDecodeError) -> str:
    bad = data[err.start : err.start + 1]
    return f"byte 0x{bad.hex()} at byte offset {err.start}" if bad else f"byte offset {err.start}"


def decode_text(data: bytes, encoding: str | None = None) -> str:
    """Decode the bytes of a text file.

    Parameters
    ----------
    data : bytes
        The raw file contents.
    encoding : str, optional
        Force this codec (any name Python knows). Without it, a UTF-16 file with a
        byte-order mark is read as such, else UTF-8 (BOM optional), cp950 and
        big5hkscs are tried in turn.

    Returns
    -------
    str
        The text, without a byte-order mark. No normalization is applied here.

    Raises
    ------
    SettingsError
        ``encoding`` is not a codec name Python knows.
    TextInputError
        The bytes are not valid in the forced encoding, or in none of the automatic
        ones; the message names the offset of the first bad byte.
    """
    if isinstance(data, str):  # tolerate already-decoded text
        return data
    data = bytes(data)

    if encoding is not None:
        name = _canonical(encoding)
        try:
            text = data.decode(name)
        except UnicodeDecodeError as err:
            raise TextInputError(
                f"the text is not valid {encoding} ({_describe(data, err)}); "
                "pass the right --encoding (e.g. utf-8, cp950, big5hkscs)"
            ) from None
        return text.removeprefix("\ufeff")

    if data.startswith((codecs.BOM_UTF16_LE, codecs.BOM_UTF16_BE)):
        try:
            return data.decode("utf-16").removeprefix("\ufeff")
        except UnicodeDecodeError:
            pass  # not really UTF-16: fall through to the usual attempts

    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as err:
        utf8_error = err
    for name in AUTO_ENCODINGS[1:]:
        try:
            return data.decode(name)
        except UnicodeDecodeError:
            continue
    raise TextInputError(
        f"the text is not valid UTF-8 ({_describe(data, utf8_error)}) nor Big-5 (cp950, big5hkscs); "
        "save it as UTF-8 or pass --encoding NAME"
    )
