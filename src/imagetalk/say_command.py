"""The ``say`` command's options and its one job, shared by ``imagetalk say`` and ``imagetalk batch``.

A front end beside :mod:`imagetalk.cli`: the options are declared here once, so that a row of a batch
jobs file is read by the very parser ``imagetalk say`` uses (a bad value gives the same one-line
message), and :func:`run_say` is the one body both commands run (it calls the composition layer,
:mod:`imagetalk.pipeline` and :mod:`imagetalk.recorded`, and nothing below it).
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import os
import re
import sys
import time
from pathlib import Path
from typing import NoReturn

from imagetalk.errors import RecordingError, SettingsError, TextInputError
from imagetalk.files import check_output_path
from imagetalk.options import add_option_arguments
from imagetalk.settings import LifeSettings, Settings, TimingRules, parse_emotions, parse_look, parse_pose

__all__ = ["Parser", "RaisingParser", "add_say_arguments", "add_output_arguments", "add_text_arguments",
           "add_face_arguments", "add_settings_arguments", "read_text", "text_of", "points_of", "settings_of",
           "check_output", "check_recording", "run_say", "SAY_HELP"]

#: Where the one-line messages about a bad option send the user.
SAY_HELP = "see 'imagetalk say --help'"


def _box(text: str) -> tuple[float, float, float, float]:
    try:
        x, y, w, h = (float(part) for part in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"--box wants X,Y,W,H in pixels, got {text!r}") from None
    if w <= 0 or h <= 0:
        raise argparse.ArgumentTypeError(f"--box width and height must be positive, got {text!r}")
    return x, y, w, h


class Parser(argparse.ArgumentParser):
    """argparse, but a mistake is one line like every other error, not the whole usage."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        # Text may start with a minus and a digit ("-5.5°C 很冷"); argparse would take it for an option, as it
        # takes only plain negative numbers for values. No option of ours starts with a digit.
        self._negative_number_matcher = re.compile(r"^-\d")

    def error(self, message: str) -> NoReturn:
        print(f"imagetalk: {message}; see '{self.prog} --help'", file=sys.stderr)
        sys.exit(2)


class RaisingParser(Parser):
    """The same parser for values that are not typed on a command line (a batch row): a mistake raises
    :class:`SettingsError` with the line ``imagetalk say`` would print, instead of ending the process."""

    def error(self, message: str) -> NoReturn:
        raise SettingsError(f"{message}; see '{self.prog} --help'")


def add_settings_arguments(command: argparse.ArgumentParser, **defaults: object) -> None:
    """Every setting that has a flag (Settings, TimingRules, LifeSettings); ``defaults`` overrides a few."""
    add_option_arguments(command, (Settings, TimingRules, LifeSettings), **defaults)


def add_face_arguments(command: argparse.ArgumentParser) -> None:
    """How the mask is placed: ``--mask``, ``--box``, ``--points``, ``--face``, ``--frame-time``."""
    command.add_argument("--mask", metavar="MASK.json", help="use a mask saved by 'imagetalk fit' instead "
                         "of finding the face")
    command.add_argument("--box", type=_box, metavar="X,Y,W,H", help="place the generic mask in this box "
                         "(pixels) instead of finding the face: for drawings landmarks miss")
    command.add_argument("--points", metavar="RX,RY;LX,LY;MRX,MRY;MLX,MLY", help="place the mask by the "
                         "subject's right eye, left eye, right and left mouth corner (pixels; the subject's "
                         "right is the image's left): for drawings landmarks miss")
    command.add_argument("--face", type=int, default=0, metavar="N", help="which face, largest first, equal "
                         "sizes left to right; 'imagetalk faces IMAGE' shows the numbers (default 0)")
    command.add_argument("--frame-time", type=float, metavar="SECONDS", help="for a video: the frame to "
                         "use (default: the first with a face)")


def add_output_arguments(command: argparse.ArgumentParser) -> None:
    """The video, the seed, every setting, and the extra exports."""
    command.add_argument("-o", "--output", default=None, metavar="OUT.mp4",
                         help="the video to write: .mp4, .mov, .mkv, .webm, .gif, or DIR/ for PNG frames and a WAV")
    command.add_argument("--seed", type=int, default=0, help="makes blinking and motion reproducible")
    add_settings_arguments(command)
    command.add_argument("--pool", metavar="POOL.json", help="use your own key-frame expressions and their gaze "
                         "(saved by the web app's expression editor) on top of the packaged ones")
    command.add_argument("--timeline", metavar="OUT.json", help="also write the whole timeline as JSON "
                         "(syllables, mouth keys, blinks, head curve, emotions, gaze)")
    command.add_argument("--visemes", metavar="OUT.tsv", help="also write the mouth shapes as Rhubarb Lip "
                         "Sync TSV (time, letter A-H or X), for 2D animation")
    command.add_argument("--params", metavar="OUT.bin", help="also write the per-frame vertex offsets and "
                         "head pose as a compact stream (.bin) or JSON (.json): model-based coding, paper §1.1.3")
    command.add_argument("--quiet", action="store_true", help="no progress bar")


def add_text_arguments(command: argparse.ArgumentParser) -> None:
    """TEXT, ``--text-file`` and ``--encoding``."""
    command.add_argument("text", metavar="TEXT", nargs="?", help="Chinese text, Traditional or Simplified")
    command.add_argument("--text-file", metavar="FILE", help="read the text from FILE (UTF-8 or Big-5), - for "
                         "standard input")
    command.add_argument("--encoding", help="force the text file's encoding: utf-8, cp950 or big5hkscs")


def add_say_arguments(say: argparse.ArgumentParser) -> None:
    """Every argument of ``imagetalk say``: IMAGE, the text, the recording, the face and the output."""
    say.add_argument("image", metavar="IMAGE", help="a face picture, or a video clip to take a frame from")
    add_text_arguments(say)
    say.add_argument("--from-timeline", metavar="IN.json", help="re-render a timeline saved with --timeline, "
                     "without the voice (the video is silent, or has the sound of --audio); no TEXT needed")
    say.add_argument("--audio", metavar="FILE", help="speak your own recording instead of a voice (WAV, MP3, M4A, "
                     "FLAC, OGG or a video's sound), its transcript as TEXT, --text or --text-file")
    say.add_argument("--text", dest="transcript", metavar="T", help="the text, as an option (same as TEXT)")
    say.add_argument("--reading-voice", default="espeak", metavar="NAME", help="with --audio: the voice that "
                     "reads the text to find its syllables in the recording (default espeak)")
    add_face_arguments(say)
    add_output_arguments(say)
    say.set_defaults(voice=None)  # not given: the mask file's voice if it names one, else the default


def points_of(text: str | None):
    """``--points`` read as four (x, y) pairs, or ``None``."""
    from imagetalk import pipeline  # already loaded by every caller

    return None if text is None else pipeline.parse_points(text)


def read_text(args: argparse.Namespace) -> str:
    """The text of TEXT or ``--text-file`` (decoded as UTF-8 or Big-5).

    Raises
    ------
    TextInputError
        If neither is given or the file cannot be read.
    """
    if args.text_file is not None:
        if args.text is not None:
            raise SettingsError("give the text either as TEXT or with --text-file, not both")
        try:
            data = sys.stdin.buffer.read() if args.text_file == "-" else Path(args.text_file).read_bytes()
        except OSError as error:
            raise TextInputError(f"cannot read text file {args.text_file!r} ({error.strerror}); check the "
                                 "path") from None
        from imagetalk import pipeline

        return pipeline.decode_text(data, args.encoding)
    if args.text is None:
        raise TextInputError("no text given; type it after the image, or use --text-file FILE")
    return args.text


def text_of(args: argparse.Namespace) -> str | None:
    """The say command's text: TEXT, ``--text`` or ``--text-file``; ``None`` where a recording or a timeline
    may come without one."""
    if args.transcript is not None:
        if args.text is not None:
            raise SettingsError("give the text either as TEXT or with --text, not both")
        args.text = args.transcript
    quiet = (args.from_timeline or args.audio) and args.text is None and args.text_file is None
    return None if quiet else read_text(args)


def settings_of(args: argparse.Namespace) -> Settings:
    """The settings the options name; each range is checked where it is declared."""
    return Settings(fps=args.fps, size=args.size, voice=args.voice or Settings().voice, rate=args.rate,
                    timing=TimingRules(coarticulation=args.coarticulation),
                    life=LifeSettings(blink=not args.no_blink, head=args.head, jitter_px=args.jitter,
                                      gaze=args.gaze, look=parse_look(args.look),
                                      pose=parse_pose(args.pose)),
                    emotions=parse_emotions(args.emotion), ease=args.ease, frame=args.frame)


def check_output(path: str, *inputs: str | None, check=check_output_path) -> None:
    """Refuse an output that is one of the inputs, or (``check``) cannot be a file."""
    target = Path(path)
    for source in inputs:
        if source and Path(source).exists() and target.exists() and os.path.samefile(source, target):
            raise SettingsError(f"the output {path!r} is the input file; choose another output path")
    check(target)


def check_recording(path: str | None) -> None:
    """Refuse a recording that is not there, before any work (the rest is checked as it is read)."""
    if path is not None and not os.path.isfile(path):
        raise RecordingError(f"recording {path!r} does not exist; give the path of a sound or video file")


def _video_output(path: str, *inputs: str | None) -> str:
    """The video's path, its format chosen (and checked) by the name, before any work; say what the name implies."""
    from imagetalk import pipeline

    check_output(path, *inputs, check=lambda _target: None)  # the input named as the output: say that first
    output = pipeline.check_video_output(path)
    check_output(str(output.path), *inputs, check=lambda _target: None)
    if output.suffix_added:
        print(f"imagetalk: writing {output} (no extension given)", file=sys.stderr)
    if output.format.warning:
        print(f"imagetalk: {output.format.warning.format(name=output)}", file=sys.stderr)
    return str(output)


def run_say(args: argparse.Namespace, image_path: str, text: str | None, face_args: argparse.Namespace | None,
            one_video: bool = True) -> str:
    """Fit the face, speak (or replay) and write the video and exports that ``args`` name.

    Parameters
    ----------
    args : argparse.Namespace
        The say options (``say`` or ``demo``'s parser, or a batch row read by the same parser).
    image_path : str
        The picture or clip.
    text : str or None
        The text; ``None`` only with ``--audio`` or ``--from-timeline``.
    face_args : argparse.Namespace or None
        Where the face options are (``--mask``, ``--box``, ...); ``None``: find the face.
    one_video : bool
        This process makes this one video and no other (``imagetalk say``): each model is dropped once its
        step is done (:mod:`imagetalk.footprint`). A batch worker, which makes many, keeps them all loaded.

    Returns
    -------
    str
        The line that says what was written (``wrote out.mp4: 4 syllables, ...``).
    """
    from imagetalk import footprint, pipeline, streamed

    output = _video_output(args.output or "out.mp4", image_path, getattr(args, "mask", None))
    for extra in filter(None, (args.timeline, args.visemes, args.params)):
        check_output(extra, image_path)
    settings = settings_of(args)
    saved = getattr(args, "from_timeline", None)
    timeline = pipeline.load_timeline(saved) if saved else None
    pool = pipeline.expression_pool(args.pool)
    started, progress = time.perf_counter(), not args.quiet and sys.stderr.isatty()
    if face_args is not None:
        pixels, name = pipeline.read_face(image_path, face_args.frame_time)
        face = pipeline.fit_face(pixels, name, face_args.mask, face_args.box, points_of(face_args.points),
                                 face_args.face)
    else:
        face = pipeline.fit_face(pipeline.read_face(image_path)[0], image_path)
    # One video in this process: models dropped after their steps, the voice given a core fewer (restored
    # after, for a Python caller of run_say that goes on).
    with footprint.one_video() if one_video else contextlib.nullcontext():
        if args.voice is None and face.mask.voice:  # the voice chosen for this face with 'fit --voice'
            settings = dataclasses.replace(settings, voice=face.mask.voice)
        audio = getattr(args, "audio", None)
        if audio is not None:
            from imagetalk import recorded
        if timeline is not None:
            video = (recorded.replay_recording(face, audio, timeline, settings, pool) if audio is not None
                     else pipeline.replay(face, timeline, settings, pool))
        elif audio is not None:
            video = recorded.say_recording(face, audio, text, settings, args.seed, pool, args.reading_voice)
            if text is None:  # shown, so that a wrong word can be corrected and run again with --text
                print(f"heard: {''.join(s.text for s in video.timeline.syllables)}", file=sys.stderr)
        else:  # the voice, the drawing and the encoding at once: written as it is made
            video = streamed.save_said(face, text, output, settings, args.seed, pool, progress, release=one_video)
        if timeline is not None or audio is not None:
            video.save(output, progress=progress)
    pipeline.write_exports(video, args.timeline, args.visemes, args.params)
    elapsed = time.perf_counter() - started
    syllables = len(video.timeline.syllables)
    (width, height), framing = video.view.size_px, pipeline.framing_of(video.face, video.view.crop_px)
    return (f"wrote {output}: {syllables} syllables, {video.speech.duration_s:.1f} s of speech, "
            f"{video.n_frames} frames of {width}x{height} framed {framing}, in {elapsed:.1f} s")
