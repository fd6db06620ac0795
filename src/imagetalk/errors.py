"""Errors that Image Talk reports to users.

Every error names the bad value and says how to fix it, in one line. The CLI
prints ``imagetalk: <message>`` and exits with the class's ``exit_code``; it
never shows a traceback for these.
"""

from __future__ import annotations

__all__ = [
    "ImageTalkError",
    "ImageInputError",
    "FaceNotFoundError",
    "TextInputError",
    "MaskFileError",
    "VoiceError",
    "OutputError",
    "SettingsError",
    "TimelineFileError",
    "RecordingError",
]


class ImageTalkError(Exception):
    """Base class: a problem with the user's input or set-up, not a bug."""

    exit_code = 1


class SettingsError(ImageTalkError, ValueError):
    """A command-line option or setting is out of range or unknown (also a ``ValueError``: a bad value)."""

    exit_code = 2


class ImageInputError(ImageTalkError):
    """The image or video file is missing, unreadable or not an image."""

    exit_code = 3


class FaceNotFoundError(ImageTalkError):
    """No face could be found to fit the Talk Mask to."""

    exit_code = 4


class TextInputError(ImageTalkError):
    """The text is empty, undecodable, or has nothing speakable in it."""

    exit_code = 5


class MaskFileError(ImageTalkError):
    """A saved mask file is broken or does not fit the image."""

    exit_code = 6


class VoiceError(ImageTalkError):
    """A voice is unknown, not installed, or failed to speak."""

    exit_code = 7


class OutputError(ImageTalkError):
    """The output file cannot be written."""

    exit_code = 8


class TimelineFileError(ImageTalkError):
    """A saved timeline file is broken or of another version."""

    exit_code = 9


class RecordingError(ImageTalkError):
    """A recording cannot be used: unreadable, silent, too long, or its transcript does not match it."""

    exit_code = 10
