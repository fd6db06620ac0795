"""The whole chain, composed: image + Chinese text -> a talking face.

    text -> syllables -> speech -> timeline             (speak, animate)
    image -> landmarks -> fitted Talk Mask               (read_face, fit_face)
    FaceView(face) . pose(timeline, t) -> render -> MP4  (imagetalk.view, Video.save)

Each arrow is one stage in its own package; the stages meet only here (and in :mod:`imagetalk.view`,
where a pose is drawn), only through the types in :mod:`imagetalk.types`. The front ends (the CLI, the
live window, the web app) call this module and nothing below it.

The stages that need OpenCV, numba, PyAV or LiteRT are imported where they are first used, not at the
top, so that ``imagetalk pinyin`` and ``--help`` start in a fraction of a second
(``benchmarks/bench_startup.py``); the view's names are loaded on first access (PEP 562).
"""

from __future__ import annotations

import dataclasses
import functools
import importlib
import itertools
import json
import os
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from imagetalk.animate.algebra import concat, first_change_s, shift, shift_spans, since, with_mouth
from imagetalk.animate.emotion import EMOTIONS
from imagetalk.animate.export import params_file, timeline_from_json, timeline_to_json, visemes_tsv
from imagetalk.animate.life import LifeSettings, add_life, head_pose
from imagetalk.animate.timing import TimingRules, build_timeline, shaping_lead_s
from imagetalk.animate.visemes import viseme
from imagetalk.errors import FaceNotFoundError, ImageInputError, TimelineFileError, VoiceError
from imagetalk.files import SampleSpool, atomic_path, read_json
from imagetalk.settings import LIVE_FPS, LIVE_SIZE_PX, PLAYBACK_LEAD_S, TAIL_S, VIDEO_LEAD_S, Settings
from imagetalk.speech import (
    DEFAULT_VOICE,
    check_pool,
    fetch_weights,
    get_voice,
    list_voices,
    speak_clauses,
    speak_into,
    voice_groups,
    voices,
)
from imagetalk.text.decode import decode_text
from imagetalk.text.show import items_json, reading_line
from imagetalk.text.syllables import to_items
from imagetalk.types import EmotionSegment, ExpressionPool, Face, MouthKey, Pause, Speech, Syllable, Timeline

if TYPE_CHECKING:
    from imagetalk.view import FaceView

__all__ = [
    "VIDEO_LEAD_S", "PLAYBACK_LEAD_S", "TAIL_S", "LIVE_FPS", "LIVE_SIZE_PX",
    "Settings", "TimingRules", "LifeSettings", "Face", "Video", "EMOTIONS",
    "read_face", "phone_photo_kind", "fit_face", "expression_pool",
    "voices", "list_voices", "voice_groups", "fetch_weights", "record_pool", "check_pool",
    "voice_of", "speak", "speak_stream", "pad_speech", "lead_for", "speak_padded", "animate", "idle_timeline",
    "frames", "offsets", "say", "video_of", "replay", "load_timeline",
    "shift", "shift_spans", "concat", "with_mouth", "since", "first_change_s",
    "write_exports", "items_json", "reading_line", "decode_text", "save_mask", "save_preview",
]

#: Names loaded on first access, from the modules that need the face stage (OpenCV) and the renderer.
_LAZY = {**dict.fromkeys(("FaceView", "Poser", "pose_at", "output_size", "draw_mask_overlay", "framing_of",
                          "frame_box", "default_framing", "save_faces_preview", "mouth_parameters", "eye_parameters"),
                         "imagetalk.view"),
         **dict.fromkeys(("Box", "box_of", "move_mask_box", "drag_mask", "move_iris", "mask_folds",
                          "expression_from_vertices", "parse_points", "ARTICULATION", "articulated_mouth"),
                         "imagetalk.editing"),
         "load_talk_mask": "imagetalk.face.mask", "check_video_output": "imagetalk.media.formats",
         "list_faces": "imagetalk.face.search", "source_scale": "imagetalk.media.size"}
__all__ += sorted(_LAZY)
_SENTENCE_ENDS, _VIDEO_SCAN_S = "。！？!?.…\n", 10.0


def __getattr__(name: str) -> Any:
    # The view and the editors pull in the face stage (OpenCV): loaded only when a front end first asks.
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


@dataclass(frozen=True, eq=False)
class Video:
    """A talking face as plain data: the face, its speech, its timeline and the frame rate.

    Frames come from a :class:`FaceView` of the face (:func:`frames`); the methods below build one
    view on first use and keep it, for a one-line Python API.

    Attributes
    ----------
    face : Face
        The fitted face being animated.
    speech : Speech
        Audio and the time span of every syllable.
    timeline : Timeline
        Everything that moves, on the speech's clock.
    fps : int
        Frames per second.
    size : int or None
        Long side of the frames in pixels; ``None`` keeps the image's size (at most 1920).
    pool : ExpressionPool or None
        The key-frame expressions; ``None`` for the packaged ones.
    """

    face: Face
    speech: Speech
    timeline: Timeline
    fps: int
    size: int | None = None
    pool: ExpressionPool | None = None

    @functools.cached_property
    def view(self) -> FaceView:
        """The face's view at this video's size, built once."""
        from imagetalk.view import FaceView

        return FaceView.of(self.face, self.size, self.pool, self.timeline.crop_px)

    @property
    def n_frames(self) -> int:
        """Frames needed to cover the whole utterance."""
        from imagetalk.media.video import frame_count

        return frame_count(self.speech.duration_s, self.fps)

    def frame_at(self, time_s: float) -> np.ndarray:
        """The ``(H, W, 3)`` uint8 RGB frame at ``time_s``."""
        return self.view.frame(self.timeline, time_s)

    def pose_at(self, time_s: float) -> np.ndarray:
        """Every mask vertex at ``time_s``, ``(V, 2)`` in source-image pixels."""
        return self.view.pose(self.timeline, time_s)

    def frames(self) -> Iterator[np.ndarray]:
        """Every frame, in order."""
        return frames(self, self.view)

    def offsets(self) -> Iterator[np.ndarray]:
        """Each frame's vertex positions minus the neutral ones, in source pixels."""
        return offsets(self, self.view)

    def head_poses(self) -> Iterator[tuple[float, float, float, float, float]]:
        """Each frame's ``(yaw_deg, pitch_deg, roll_deg, x_px, y_px)`` (:func:`head_pose`), at the offsets' times."""
        return (head_pose(self.timeline.head, index / self.fps) for index in range(self.n_frames))

    def save(self, path: str | os.PathLike[str], progress: bool = False) -> Path:
        """Write it (atomically) as the name says: .mp4 .mov .mkv .webm .gif, or ``frames/`` (PNGs and a WAV)."""
        from imagetalk.media.video import write_video

        return write_video(path, self.frames(), self.n_frames, self.fps, self.speech.audio,
                           self.speech.sample_rate, progress=progress)


def phone_photo_kind(data: bytes) -> str | None:
    """``"HEIC"`` or ``"AVIF"`` when ``data`` begins like a phone photo of that kind, else ``None``."""
    from imagetalk.media.phone import phone_format

    return phone_format(data)


def read_face(path: str | os.PathLike[str], frame_time_s: float | None = None) -> tuple[np.ndarray, str]:
    """Read the picture to animate: a still image, or a frame of a video clip.

    For a video, the frame at ``frame_time_s`` is used, or else the first
    frame (in the first ten seconds) in which a face is found.

    Returns
    -------
    (image, description)
        RGB pixels and a short description of where they came from.
    """
    from imagetalk.face.landmarks import find_faces
    from imagetalk.media.image import is_video, load_image, video_frames

    if not is_video(path):
        return load_image(path), str(path)
    start = frame_time_s or 0.0
    for time_s, frame in video_frames(path, start_s=start):
        if frame_time_s is not None or find_faces(frame):
            return frame, f"{path} at {time_s:.2f} s"
        if time_s > start + _VIDEO_SCAN_S:
            break
    if frame_time_s is not None:
        raise ImageInputError(f"video {str(path)!r} has no frame at {frame_time_s} s; choose an earlier "
                              "--frame-time")
    raise FaceNotFoundError(f"no face found in the first {_VIDEO_SCAN_S:.0f} s of {str(path)!r}; choose a frame "
                            "with --frame-time, or fit the mask by hand with --box or --mask")


def fit_face(image: np.ndarray, name: str = "the image", mask_path: str | os.PathLike[str] | None = None,
             box_px: tuple[float, float, float, float] | None = None,
             points: tuple[tuple[float, float], ...] | None = None, face_index: int = 0, faces=None) -> Face:
    """Fit the Talk Mask: from a saved mask file, a box, four points, or face landmarks; then find the irises.

    The mask's ``irises`` are found in the picture (:func:`imagetalk.face.iris.find_irises`) unless a
    mask file stores them.

    Parameters
    ----------
    image : (H, W, 3) uint8 array
        The picture, RGB.
    name : str
        How to name the picture in errors.
    mask_path : path-like, optional
        A mask saved by ``imagetalk fit``.
    box_px : (x, y, w, h), optional
        Place the generic mask in this box (the paper's global tool).
    points : four (x, y) pairs, optional
        The subject's right eye, left eye, right and left mouth corner, in pixels.
    face_index : int
        Which face of ``list_faces`` (largest first, equal sizes left to right), when landmarks are used.
    faces : tuple of FaceLandmarks, optional
        ``list_faces(image)``, if already found: the picture is then not searched again.

    Raises
    ------
    FaceNotFoundError
        If landmarks are needed and no face is found.
    """
    from imagetalk.face.iris import with_irises
    from imagetalk.face.mask import fit_image, fit_to_box, fit_to_points, load_fitted_mask, load_talk_mask

    height, width = image.shape[:2]
    image = np.ascontiguousarray(image[: height - height % 2, : width - width % 2])
    size = (image.shape[1], image.shape[0])
    generic = load_talk_mask()
    if mask_path is not None:
        mask = load_fitted_mask(mask_path, generic, size)
    elif box_px is not None:
        mask = fit_to_box(generic, box_px, size)
    elif points is not None:
        mask = fit_to_points(generic, *points, size)
    else:
        mask = fit_image(generic, image, face_index, name, faces)
    # Every mask gets its irises here, however it was placed; a mask file's own (set by hand) are kept.
    return Face(image, with_irises(image, mask, generic))


@functools.lru_cache(maxsize=4)
def voice_of(name: str):
    """The voice called ``name``, loaded once per process (the neural voice takes a few tenths of a second)."""
    return get_voice(name)


def record_pool(folder: str | os.PathLike[str], voice: str = DEFAULT_VOICE, progress=None,
                overwrite: bool = False):
    """Fill ``folder`` with every syllable spoken by ``voice``: the paper's phoneme pool (``imagetalk pool build``).

    Returns the pool's report (``.summary()``, ``.complete``); see :func:`imagetalk.speech.build_pool`.
    """
    from imagetalk.speech import build_pool

    return build_pool(folder, get_voice(voice), progress=progress, overwrite=overwrite)


def speak(text: str, voice: str = DEFAULT_VOICE, rate: float = 1.0) -> Speech:
    """Chinese text to audio with the time span of every syllable.

    The same syllables, with their tones after sandhi, drive the voice and
    the lips, so the two can never disagree.
    """
    items = to_items(text)
    return voice_of(voice).speak(items, rate=rate)


def speak_stream(text: str, voice: str = DEFAULT_VOICE, rate: float = 1.0) -> Iterator[Speech]:
    """Like :func:`speak`, clause by clause (the pieces play back to back), so playback can start sooner."""
    return speak_clauses(voice_of(voice), to_items(text), rate)


def pad_speech(speech: Speech, lead_s: float = VIDEO_LEAD_S, tail_s: float = TAIL_S) -> Speech:
    """Silence before and after the speech.

    The mouth must take its shape before the first sound (paper §4.1, rule 1)
    and close again after the last one, so the video needs a moment of
    silence at each end.
    """
    lead = round(lead_s * speech.sample_rate)
    tail = round(tail_s * speech.sample_rate)
    audio = np.concatenate([np.zeros(lead, np.float32), np.asarray(speech.audio, np.float32),
                            np.zeros(tail, np.float32)])
    return Speech(audio, speech.sample_rate, speech.items, shift_spans(speech.spans_s, lead / speech.sample_rate),
                  speech.voice)


def lead_for(speech: Speech, settings: Settings = Settings(), most_s: float = PLAYBACK_LEAD_S) -> float:
    """The shortest lead silence that lets the mouth shape the first syllable before its sound.

    For playback that should start at once (the web page, the live window):
    ``pad_speech(speech, lead_for(speech, settings))`` delays the first sound
    only as long as the mouth needs to move from rest into the first shape
    (paper §4.1, rule 1), at most ``most_s``.
    """
    return min(most_s, shaping_lead_s(speech.items, speech.spans_s, settings.timing))


def speak_padded(text: str, voice: str = DEFAULT_VOICE, rate: float = 1.0, lead_s: float = VIDEO_LEAD_S,
                 tail_s: float = TAIL_S) -> Speech:
    """``pad_speech(speak(text, voice, rate), lead_s, tail_s)``, without holding the sound track in memory.

    The text is spoken clause by clause (:func:`~imagetalk.speech.speak_into`)
    and each clause's samples go straight to a nameless temporary file
    (:class:`~imagetalk.files.SampleSpool`); only the syllables' spans stay in
    memory. The returned audio is a read-only array mapped from that file, so
    a 30-minute text takes about the memory of a short one, and the file
    disappears with the array (or the process).

    Returns
    -------
    Speech
        Equal to ``pad_speech(speak(text, voice, rate), lead_s, tail_s)``:
        the same samples and the same spans.
    """
    items = to_items(text)  # as speak(): the text is checked before the voice is loaded
    spoken = voice_of(voice)
    sample_rate = spoken.sample_rate
    lead, tail = round(lead_s * sample_rate), round(tail_s * sample_rate)
    with SampleSpool() as spool:
        spool.append(np.zeros(lead, np.float32))
        joined = speak_into(spoken, items, rate, spool.append)
        if joined.sample_rate != sample_rate:  # a voice must speak at the rate it announces
            raise VoiceError(f"voice {voice!r} announced {sample_rate} Hz but spoke at {joined.sample_rate} Hz")
        spool.append(np.zeros(tail, np.float32))
        audio = spool.samples()
    return Speech(audio, sample_rate, joined.items, shift_spans(joined.spans_s, lead / sample_rate), joined.voice)


def animate(speech: Speech, settings: Settings = Settings(), seed: int = 0) -> Timeline:
    """Speech to a full timeline: mouth key frames by the paper's viseme and timing rules,
    plus the gaze (talking statistics inside phrases), blinks, the head pose curve, perturbation and the
    emotion held under the speech."""
    shapes = [viseme(item.initial, item.final) if isinstance(item, Syllable) else () for item in speech.items]
    timeline = build_timeline(speech.items, speech.spans_s, shapes, speech.duration_s, settings.timing)
    timeline = add_life(timeline, settings.life, seed)
    emotions = _sentence_emotions(speech, settings.emotions)
    return dataclasses.replace(timeline, emotions=emotions, ease=settings.ease)


def idle_timeline(duration_s: float, settings: Settings = Settings(), seed: int = 0) -> Timeline:
    """A face alive but silent for ``duration_s``: gaze (listening statistics), blinks, head motion,
    perturbation, and the emotion if any. A longer one starts exactly like a shorter one with the same seed."""
    timeline = add_life(Timeline(duration_s, (MouthKey(0.0, "rest"),)), settings.life, seed)
    emotions = tuple(EmotionSegment(-1.0, duration_s + 1.0, name, strength) for name, strength in settings.emotions[:1])
    return dataclasses.replace(timeline, emotions=emotions, ease=settings.ease)


def _sentence_emotions(speech: Speech, emotions: tuple[tuple[str, float], ...]) -> tuple[EmotionSegment, ...]:
    """One emotion per sentence, in order; the last one holds for the remaining sentences.

    Sentences end at full stops, question and exclamation marks, ellipses and
    line breaks. The first segment starts, and the last ends, beyond the
    video, so a single emotion never fades at its ends.
    """
    if not emotions:
        return ()
    # The next emotion starts in the middle of the pause, so it has faded in when the next sentence begins.
    ends = [(start + end) / 2 for item, (start, end) in zip(speech.items, speech.spans_s, strict=True)
            if isinstance(item, Pause) and any(mark in item.text for mark in _SENTENCE_ENDS)]
    bounds = [-1.0, *ends[: len(emotions) - 1], speech.duration_s + 1.0]
    return tuple(EmotionSegment(start, end, name, strength)
                 for (start, end), (name, strength) in zip(itertools.pairwise(bounds), emotions, strict=False))


def frames(video: Video, view: FaceView | None = None) -> Iterator[np.ndarray]:
    """Every frame of ``video``, in order, drawn by ``view`` (the video's own if ``None``)."""
    view = view or video.view
    yield from view.frames(video.timeline, [index / video.fps for index in range(video.n_frames)])


def offsets(video: Video, view: FaceView | None = None) -> Iterator[np.ndarray]:
    """Each frame's vertex positions minus the neutral ones, in source pixels: what the web page and
    the parameter stream carry instead of pixels."""
    view = view or video.view
    neutral = video.face.mask.vertices_px
    for index in range(video.n_frames):
        yield view.pose(video.timeline, index / video.fps) - neutral


def say(image: str | os.PathLike[str] | np.ndarray | Face, text: str, settings: Settings = Settings(),
        seed: int = 0, pool: ExpressionPool | None = None) -> Video:
    """Make a face talk: the Python API in one call.

    Parameters
    ----------
    image : path, RGB array or Face
        The face picture (a path may name a video clip), or a face already fitted.
    text : str
        Chinese text, Traditional or Simplified.
    settings : Settings
        Frame rate, size, voice, timing and life-like motion.
    seed : int
        Makes blinking and motion reproducible.
    pool : ExpressionPool, optional
        The key-frame expressions; the packaged ones by default (see :func:`expression_pool`).

    Returns
    -------
    Video
        Call ``.save("out.mp4")`` to write it. Its sound track is kept in a
        nameless temporary file, not in memory (see :func:`speak_padded`), so
        the text may be as long as you like.

    Examples
    --------
    >>> import imagetalk  # doctest: +SKIP
    >>> imagetalk.say("face.jpg", "你好").save("hello.mp4")  # doctest: +SKIP
    """
    if isinstance(image, Face):
        face = image
    elif isinstance(image, np.ndarray):
        face = fit_face(image)
    else:
        pixels, name = read_face(image)
        face = fit_face(pixels, name)
    speech = speak_padded(text, settings.voice, settings.rate)
    timeline = animate(speech, settings, seed)
    return video_of(face, speech, timeline, settings, pool)


def video_of(face: Face, speech: Speech, timeline: Timeline, settings: Settings = Settings(),
             pool: ExpressionPool | None = None) -> Video:
    """Put a face, its speech and its timeline into a :class:`Video` at the settings' fps, size and framing."""
    from imagetalk.view import framed  # the timeline's own crop, unless the settings name a framing
    return Video(face, speech, framed(face, timeline, settings.frame), settings.fps, settings.size, pool)


def replay(face: Face, timeline: Timeline, settings: Settings = Settings(), pool: ExpressionPool | None = None
           ) -> Video:
    """Re-render a saved timeline without a voice: the video has a silent sound track."""
    rate = 22050
    silence = Speech(np.zeros(round(timeline.duration_s * rate), np.float32), rate, (), (), "none")
    if timeline.crop_px is None:  # written before framing: it showed the whole image (unless --frame says)
        timeline = dataclasses.replace(timeline, crop_px=(0, 0, *face.image.shape[1::-1]))
    return video_of(face, silence, timeline, settings, pool)


def expression_pool(path: str | os.PathLike[str] | None = None) -> ExpressionPool:
    """The packaged expressions, with a user's pool file (``--pool``) on top if given."""
    from imagetalk.face.mask import load_expressions, load_user_expressions

    base = load_expressions()
    return base if path is None else load_user_expressions(path, base)


def load_timeline(path: str | os.PathLike[str]) -> Timeline:
    """Read a timeline written with ``--timeline``.

    Raises
    ------
    TimelineFileError
        If the file is missing, not JSON, of another version, or malformed.
    """
    raw = read_json(path, TimelineFileError, "timeline", "write one with 'imagetalk say ... --timeline OUT.json'",
                    "write it again with --timeline")
    from imagetalk.face.mask import load_expressions

    return timeline_from_json(raw, known_shapes=load_expressions().names)


def write_exports(video: Video, timeline_path: str | None = None, visemes_path: str | None = None,
                  params_path: str | None = None) -> None:
    """Write the timeline JSON, Rhubarb viseme TSV and parameter stream that were asked for (atomically)."""
    if timeline_path:
        text = json.dumps(timeline_to_json(video.timeline), ensure_ascii=False, indent=1) + "\n"
        with atomic_path(timeline_path) as temp:
            temp.write_text(text, encoding="utf-8")
    if visemes_path:
        with atomic_path(visemes_path) as temp:
            temp.write_text(visemes_tsv(video.timeline), encoding="utf-8")
    if params_path:
        data = params_file(video.offsets(), video.fps, video.head_poses(), str(params_path).endswith(".json"))
        with atomic_path(params_path) as temp:
            temp.write_bytes(data)


def save_mask(face: Face, path: str | os.PathLike[str]) -> None:
    """Save the face's fitted mask as JSON (for ``--mask``)."""
    from imagetalk.face.mask import save_fitted_mask

    save_fitted_mask(face.mask, path)


def save_preview(face: Face, path: str | os.PathLike[str]) -> None:
    """Draw the fitted mesh over the image and write it as PNG (atomically)."""
    from imagetalk.face.mask import load_talk_mask
    from imagetalk.media.image import write_png
    from imagetalk.render.overlay import draw_mesh

    picture = draw_mesh(face.image, face.mask.vertices_px, face.mask.triangles,
                        fixed=load_talk_mask().roles != "face")
    write_png(path, picture)
