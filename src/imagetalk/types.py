"""Shared domain types: the values that pass between the pipeline's stages.

Every stage takes and returns these frozen dataclasses, so the stages never
need to import each other. Units are part of the names: ``_s`` is seconds,
``_px`` is image pixels, ``_norm`` is normalized image coordinates (the
paper's Figure 2: the image's upper left is (0, 0), its lower right (1, 1)),
and ``mask`` coordinates are normalized to the Talk Mask's bounding box.

Arrays inside frozen dataclasses are never written to after construction;
classes holding arrays compare by identity (``eq=False``).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

__all__ = [
    "Syllable",
    "Pause",
    "Item",
    "Speech",
    "MouthKey",
    "TimedSyllable",
    "HeadKey",
    "GazeKey",
    "EmotionSegment",
    "Timeline",
    "FaceLandmarks",
    "TalkMask",
    "Iris",
    "FittedMask",
    "Face",
    "ExpressionPool",
    "GAZE_MAX_DEG",
    "IRIS_TRAVEL",
]

#: How far the eyes turn from looking into the camera, degrees: ``(x, y)``, either way (the paper's range of
#: comfortable eye rotation). Every gaze is held inside it: the gaze model's, and a key frame's added to it.
GAZE_MAX_DEG = (20.0, 12.0)
#: How far the iris moves per unit of sin(angle), in iris diameters: it lies on a ball about its own diameter
#: from the eye's centre of rotation (issue 17's eyeball model). The renderer moves it so, and the upper lid
#: follows a third of that.
IRIS_TRAVEL = 1.03


# --------------------------------------------------------------------------- text


@dataclass(frozen=True)
class Syllable:
    """One spoken Mandarin syllable.

    Attributes
    ----------
    text : str
        The original character(s), as the user typed them (Traditional stays Traditional).
    pinyin : str
        Dictionary reading with a tone digit 1-5 (5 is neutral), ``ü`` written ``v``: ``"lv4"``.
    spoken : str
        The reading actually spoken, after tone sandhi. Both the voice and the lips follow it.
    initial : str
        Strict pinyin initial (``"zh"``, ``"b"``, ...), ``""`` for a zero initial.
    final : str
        Strict pinyin final without tone (``"iang"``, ``"v"``, ``"uei"``, ``"i"`` ...).
    zhuyin : str
        Taiwan phonetic symbols, neutral-tone dot before the syllable: ``"˙ㄇㄣ"``.
    word : str
        The word the syllable belongs to, for phrasing; ``""`` if unknown.
    """

    text: str
    pinyin: str
    spoken: str
    initial: str
    final: str
    zhuyin: str
    word: str = ""


@dataclass(frozen=True)
class Pause:
    """A silence in speech, made by punctuation or a line break.

    Attributes
    ----------
    text : str
        The punctuation that made it (``"，"``, ``"。"``, ``"\\n"`` ...).
    seconds : float
        How long the silence should last at speaking rate 1.0.
    """

    text: str
    seconds: float


Item = Syllable | Pause


# --------------------------------------------------------------------------- speech


@dataclass(frozen=True, eq=False)
class Speech:
    """Audio plus the time span of every item in it.

    Attributes
    ----------
    audio : (N,) float32 array
        Mono samples in [-1, 1].
    sample_rate : int
        Samples per second.
    items : tuple of Item
        The syllables and pauses that were spoken, in order.
    spans_s : tuple of (float, float)
        ``(start_s, end_s)`` of each item in ``items``, non-decreasing.
    voice : str
        Name of the voice that spoke.
    """

    audio: np.ndarray
    sample_rate: int
    items: tuple[Item, ...]
    spans_s: tuple[tuple[float, float], ...]
    voice: str

    @property
    def duration_s(self) -> float:
        """Length of the audio in seconds."""
        return len(self.audio) / self.sample_rate


# --------------------------------------------------------------------------- animation


@dataclass(frozen=True)
class MouthKey:
    """A mouth key frame: at ``time_s`` the mouth is ``weight`` of the way to ``shape``.

    The neutral face is the zero offset, so ``weight < 1`` is the paper's
    semi-neutral transition ``rA * Fn + rB * F_neutral`` with ``rA = weight``.

    Attributes
    ----------
    time_s : float
        When the shape is reached.
    shape : str
        Name of a basic mouth shape in the expression pool (``"rest"``, ``"open"`` ...).
    weight : float
        How far from neutral toward ``shape``, in [0, 1].
    """

    time_s: float
    shape: str
    weight: float = 1.0


@dataclass(frozen=True)
class TimedSyllable:
    """A syllable placed in time, with the mouth shapes it is made of.

    Attributes
    ----------
    text, spoken : str
        As in :class:`Syllable`.
    start_s, end_s : float
        The syllable's span in the audio (the paper's a..d).
    shapes : tuple of str
        The key frames F1..Fn of its viseme.
    """

    text: str
    spoken: str
    start_s: float
    end_s: float
    shapes: tuple[str, ...]


@dataclass(frozen=True)
class HeadKey:
    """A sample of the head pose curve (paper §5.3).

    Attributes
    ----------
    time_s : float
        When.
    yaw, pitch, roll : float
        Degrees: the face turns towards the image's right, nods down (the nose moves down in the
        picture) and tilts clockwise in the picture; the face turns in depth (2.5D) by yaw and pitch.
    x, y : float
        A shift of the face in the picture, pixels of the source image.
    """

    time_s: float
    yaw: float
    pitch: float
    roll: float
    x: float = 0.0
    y: float = 0.0


@dataclass(frozen=True)
class GazeKey:
    """Where the eyes look at one moment; between keys the direction moves linearly.

    A saccade is two keys: its start (the old direction) and its end, 25 ms + 2.4 ms per degree later.

    Attributes
    ----------
    time_s : float
        When.
    x_deg, y_deg : float
        Eye rotation from looking into the camera: ``x_deg`` positive towards the image's right,
        ``y_deg`` positive up.
    """

    time_s: float
    x_deg: float
    y_deg: float


@dataclass(frozen=True)
class EmotionSegment:
    """An expression held under the speech from ``start_s`` to ``end_s``.

    Attributes
    ----------
    start_s, end_s : float
        The span; the expression fades in and out at its ends.
    name : str
        An emotion in the expression pool (``"happy"``, ``"sad"`` ...).
    strength : float
        How strongly, in [0, 1].
    """

    start_s: float
    end_s: float
    name: str
    strength: float = 1.0


@dataclass(frozen=True)
class Timeline:
    """Everything that moves the face over time; each frame is a pure function of it.

    Attributes
    ----------
    duration_s : float
        Length of the whole utterance.
    keys : tuple of MouthKey
        Sorted by ``time_s``; linear interpolation between neighbours (paper §2.2).
    syllables : tuple of TimedSyllable
        What was said when, for export and inspection.
    blinks_s : tuple of float
        Start time of every blink (paper §5.4).
    head : tuple of HeadKey
        The head pose curve, sampled evenly; interpolated linearly (paper §5.3).
    emotions : tuple of EmotionSegment
        Expressions held under the speech.
    jitter_px : float
        Amplitude of the smooth perturbation of the control vertices (paper §5.5).
    seed : int
        Seed of the perturbation's pattern.
    ease : bool
        Ease in and out between key frames instead of the paper's linear morph.
    crop_px : (int, int, int, int) or None
        The steady crop of the video, ``(x0, y0, x1, y1)`` half-open in source pixels (``--frame``);
        ``None`` until a video is framed (a timeline read from a file older than framing shows the whole image).
    gaze : tuple of GazeKey
        Where the eyes look, sorted by ``time_s``; empty: into the camera throughout.
    """

    duration_s: float
    keys: tuple[MouthKey, ...]
    syllables: tuple[TimedSyllable, ...] = ()
    blinks_s: tuple[float, ...] = ()
    head: tuple[HeadKey, ...] = ()
    emotions: tuple[EmotionSegment, ...] = ()
    jitter_px: float = 0.0
    seed: int = 0
    ease: bool = False
    crop_px: tuple[int, int, int, int] | None = None
    gaze: tuple[GazeKey, ...] = ()


# --------------------------------------------------------------------------- face


@dataclass(frozen=True, eq=False)
class FaceLandmarks:
    """Face landmarks found in an image (mediapipe's 468-point topology).

    Attributes
    ----------
    points_px : (468, 2) float array
        x, y of each landmark in image pixels.
    score : float
        Face presence in [0, 1].
    box_px : (float, float, float, float)
        The detector's face box ``(x, y, w, h)`` in image pixels.
    depth_px : (468,) float array or None
        The model's own depth of each landmark in image pixels, larger farther; None where not known.
    """

    points_px: np.ndarray
    score: float
    box_px: tuple[float, float, float, float]
    depth_px: np.ndarray | None = None


@dataclass(frozen=True, eq=False)
class TalkMask:
    """The generic Talk Mask: a triangle mesh over a face, in mask coordinates.

    Attributes
    ----------
    vertices : (V, 2) float array
        Vertex positions in mask coordinates; the face part spans [0, 1] x [0, 1].
    triangles : (T, 3) int array
        Vertex indices, counter-clockwise in image coordinates (y down), fixed forever.
    landmark_ids : (V,) int array
        The mediapipe landmark each vertex follows when fitted, or -1 for a vertex
        placed from the others (forehead, guard ring, border).
    roles : (V,) str array
        ``"face"`` for a control vertex, ``"guard"`` for the fixed ring around the
        head, ``"border"`` for vertices on the image frame.
    groups : mapping of str to tuple of int
        Named vertex groups: ``"outer_lip_upper"``, ``"inner_lip_lower"``, ``"jaw"`` ...
    depth : (V,) float array or None
        Each vertex's distance from the viewer on the reference face, in face heights (the mask's y
        unit), larger is farther; ``None`` for a mask made without it. The jaw turns in depth.
    """

    vertices: np.ndarray
    triangles: np.ndarray
    landmark_ids: np.ndarray
    roles: np.ndarray
    groups: Mapping[str, tuple[int, ...]] = field(default_factory=dict)
    depth: np.ndarray | None = None


@dataclass(frozen=True)
class Iris:
    """One eye's iris in the picture.

    Attributes
    ----------
    centre_px : (float, float)
        Its centre in image pixels.
    radius_px : float
        Its radius in image pixels (half the visible iris's width, lids aside).
    source : str
        How it was found: ``"model"`` (the iris landmark model), ``"blob"`` (the darkest round blob in
        the eye opening, for drawings) or ``"file"`` (set by hand in a mask file).
    """

    centre_px: tuple[float, float]
    radius_px: float
    source: str = "model"


@dataclass(frozen=True, eq=False)
class FittedMask:
    """The Talk Mask fitted to one image.

    Attributes
    ----------
    vertices_px : (V, 2) float array
        The neutral face: each mask vertex in image pixels.
    triangles : (T, 3) int array
        Same topology as the generic mask.
    image_size_px : (int, int)
        ``(width, height)`` of the image it was fitted to.
    base_norm : (float, float)
        Upper left of the mask's face box in normalized image coordinates (paper Figure 2).
    size_norm : (float, float)
        Width and height of the mask's face box in normalized image coordinates.
    angle_rad : float
        Roll of the face: the mask's x axis is rotated by this angle in the image.
    source : str
        How it was fitted: ``"landmarks"``, ``"box"``, ``"file"`` ...
    irises : tuple of (Iris or None)
        The irises of the mask's ``right_eye`` and ``left_eye`` groups, in that order (the person's
        right eye is on the image's left); empty when not looked for, None for an eye without one
        found (then that eye does not move).
    depth_px : (V,) float array or None
        Each vertex's depth in pixels, larger farther, from the face's own landmarks
        (:func:`imagetalk.face.fit.fit_to_landmarks`); None for the generic head shape
        (:func:`imagetalk.face.geometry.depth_px`).
    voice : str
        The voice chosen for this face (``imagetalk fit --voice``), which ``say --mask`` speaks with
        unless told another; ``""`` for none. Nothing guesses it from the face.
    """

    vertices_px: np.ndarray
    triangles: np.ndarray
    image_size_px: tuple[int, int]
    base_norm: tuple[float, float]
    size_norm: tuple[float, float]
    angle_rad: float = 0.0
    source: str = "landmarks"
    irises: tuple[Iris | None, ...] = ()
    depth_px: np.ndarray | None = None
    voice: str = ""


@dataclass(frozen=True, eq=False)
class ExpressionPool:
    """Key-frame expressions stored as per-vertex offsets in mask coordinates (paper §2.1).

    ``FacialExpression = GenericTalkMask + ExpressionMask``: each entry is the
    vector difference of every control vertex from the neutral mask, normalized
    by the mask's size.

    Attributes
    ----------
    offsets : mapping of str to (V, 2) float array
        Expression name to its offsets; ``"rest"`` is all zeros.
    gaze : mapping of str to (float, float)
        Where some key frames turn the eyes, ``(x_deg, y_deg)`` (x towards the image's right, y up, within
        :data:`GAZE_MAX_DEG`): while one is held the eyes turn that way by its weight (a sad face looks
        down). Key frames not named keep the eyes where the gaze model has them.
    """

    offsets: Mapping[str, np.ndarray]
    gaze: Mapping[str, tuple[float, float]] = field(default_factory=dict)

    @property
    def names(self) -> tuple[str, ...]:
        """The expression names, in pool order."""
        return tuple(self.offsets)


@dataclass(frozen=True, eq=False)
class Face:
    """A picture with the Talk Mask fitted to it.

    Attributes
    ----------
    image : (H, W, 3) uint8 array
        The neutral face, RGB, cropped to even width and height.
    mask : FittedMask
        The Talk Mask on this image.
    """

    image: np.ndarray
    mask: FittedMask
