"""The output formats, chosen by the output's name: one table, and the check made before any work.

Light on purpose (no PyAV, no OpenCV): the command line asks it before it fits the face or starts the
voice, so a name it cannot write is refused at once.
"""

from __future__ import annotations

import os
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

from imagetalk.errors import OutputError, SettingsError
from imagetalk.files import check_output_path

__all__ = ["Format", "FORMATS", "FOLDER", "Output", "check_video_output", "output_format", "FRAME_NAME",
           "SOUND_NAME", "is_frames_file"]

#: What a folder of frames holds: ``frame_000001.png`` ... (numbered from 1) and the sound track.
FRAME_NAME = "frame_{:06d}.png"
SOUND_NAME = "speech.wav"
_FOLDER_FILE = re.compile(r"frame_\d{6}\.png|speech\.wav")


@dataclass(frozen=True)
class Format:
    """How one kind of output is written.

    Attributes
    ----------
    suffix : str
        ``".mp4"`` ..., or ``"/"`` for a folder of PNG frames and a WAV.
    container : str or None
        The FFmpeg muxer; ``None`` for a folder.
    video_codec, audio_codec : str, str or None
        FFmpeg encoders; ``audio_codec`` is ``None`` when the format holds no sound.
    pix_fmt : str
        The pixel format the encoder is given.
    options : mapping of str to str
        The video encoder's options.
    audio_rate : int or None
        The sound's sample rate in the file; ``None`` keeps the voice's.
    max_fps : int or None
        Frames per second at most (frames are dropped, evenly, above it).
    note : str
        What it is for (the table in docs/render.md).
    warning : str
        Said on standard error when the format is chosen; empty for none.
    """

    suffix: str
    container: str | None
    video_codec: str
    audio_codec: str | None
    pix_fmt: str
    options: Mapping[str, str] = field(default_factory=dict)
    audio_rate: int | None = None
    max_fps: int | None = None
    note: str = ""
    warning: str = ""


#: crf 18 at ``veryfast``, searching less: a diamond motion search, one subpixel pass, no sub-blocks. On 300
#: drawn 512 px frames of a head that fills the frame that takes 40-55 % less of x264's CPU (1.2-1.3 against
#: 2.2-2.9 ms a frame) for files 1.19 times the size at the same luma PSNR (1.14 on a small face), where
#: ``superfast`` takes as little for 1.23-1.50 times and ``ultrafast`` (the floor) 0.7 ms for 4.5-7 times.
#: The encoder's thread is the longest chain of the work once the frames are drawn on two threads, so this is
#: what it saves. x264 gets the cores the drawing leaves: with one thread on two cores it spent a tenth less
#: CPU a frame than with its own choice of three (docs/performance.md).
_X264 = {"crf": "18", "preset": "veryfast", "x264-params": "me=dia:subme=1:partitions=none",
         "threads": str(max(1, (os.cpu_count() or 2) - 1))}

#: Every format that can be written, by the end of the output's name.
FORMATS: dict[str, Format] = {f.suffix: f for f in (
    Format(".mp4", "mp4", "libx264", "aac", "yuv420p", _X264, note="plays everywhere (the default)"),
    Format(".mov", "mov", "libx264", "aac", "yuv420p", _X264, note="QuickTime, for video editors"),
    # AAC plays in every Matroska player; Opus or FLAC would gain nothing audible for speech.
    Format(".mkv", "matroska", "libx264", "aac", "yuv420p", _X264, note="Matroska, for players and archives"),
    # Opus only runs at 48 kHz (or 24, 16, 12, 8); VP9's "realtime" deadline with cpu-used 8 and row threads
    # is what keeps it near H.264's speed on two cores (docs/render.md has the figures).
    Format(".webm", "webm", "libvpx-vp9", "libopus", "yuv420p",
           {"deadline": "realtime", "cpu-used": "8", "row-mt": "1", "crf": "32", "b": "0"}, audio_rate=48000,
           note="VP9 + Opus, for web pages"),
    # GIF delays are counted in hundredths of a second, and players slow anything much faster than 25 fps.
    Format(".gif", "gif", "gif", None, "pal8", max_fps=25,
           note="animated, no sound; one 256-colour palette from the first frame, ordered dither",
           warning="{name} will have no sound: a GIF holds pictures only"),
    Format("/", None, "png", "pcm_s16le", "rgb24",
           note=f"{FRAME_NAME.format(1)} ... and {SOUND_NAME} (16-bit PCM), for editing frame by frame"),
)}
FOLDER = FORMATS["/"]
_CHOICES = ", ".join(s for s in FORMATS if s != "/")


@dataclass(frozen=True)
class Output:
    """Where a video goes and how: the path (``.mp4`` added if the name had no extension) and its format."""

    path: Path
    format: Format
    suffix_added: bool = False

    def __str__(self) -> str:
        return f"{self.path}/" if self.format is FOLDER else str(self.path)


def _ends_in_separator(text: str) -> bool:
    return text.endswith("/") or text.endswith(os.sep) or bool(os.altsep and text.endswith(os.altsep))


def output_format(path: str | os.PathLike[str]) -> Output:
    """The format a name asks for, by its extension; no extension means MP4 (added to the name).

    A name ending in ``/`` is a folder of PNG frames and a WAV.

    Raises
    ------
    SettingsError
        For an extension no format has, naming the ones that work.
    OutputError
        For a name without extension that is an existing folder (did it mean a folder of frames?).

    Examples
    --------
    >>> output_format("out.webm").format.video_codec
    'libvpx-vp9'
    >>> str(output_format("take1"))
    'take1.mp4'
    >>> output_format("frames/").format.suffix
    '/'
    """
    text = os.fspath(path)
    target = Path(text)
    if _ends_in_separator(text):
        return Output(target, FOLDER)
    suffix = target.suffix.lower()
    if not suffix:
        if target.is_dir():
            raise OutputError(f"the output {text!r} is a folder; end it with / to write PNG frames into it, or give "
                              f"a file name such as {target / 'out.mp4'}")
        return Output(target.with_name(target.name + ".mp4"), FORMATS[".mp4"], suffix_added=True)
    if suffix not in FORMATS:
        raise SettingsError(f"cannot write {text!r}: choose {_CHOICES} or a folder name ending in /")
    return Output(target, FORMATS[suffix])


def is_frames_file(name: str) -> bool:
    """Whether a file name is one a folder of frames holds (so an old such folder may be replaced)."""
    return _FOLDER_FILE.fullmatch(name) is not None


def check_video_output(path: str | os.PathLike[str]) -> Output:
    """:func:`output_format`, and refuse, before any work, a place that cannot be written.

    Raises
    ------
    SettingsError
        For an extension no format has.
    OutputError
        If the folder it goes in is missing, or a folder of frames would replace a folder holding other files.
    """
    output = output_format(path)
    target = output.path
    if output.format is not FOLDER:
        check_output_path(target)
        return output
    if target.is_dir():
        others = sorted(p.name for p in target.iterdir() if not is_frames_file(p.name))
        if others:
            raise OutputError(f"cannot write frames into {str(output)!r}: it holds other files ({others[0]!r}"
                              f"{' ...' if len(others) > 1 else ''}); choose a new folder name")
    elif target.exists():
        raise OutputError(f"cannot write frames into {str(output)!r}: it is a file; choose a folder name")
    else:
        check_output_path(target)  # the folder it goes in must exist
    return output
