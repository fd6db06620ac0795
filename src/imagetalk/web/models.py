"""The bodies of the web API's requests, checked at the edge before any route runs.

A bad body is answered 422 with one line naming the field (``web/app.py``); a value pydantic cannot
judge (an unknown emotion) is left to :class:`imagetalk.pipeline.Settings`, whose error becomes a 400.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field

from imagetalk import pipeline
from imagetalk.errors import SettingsError
from imagetalk.options import default_of, option_of

__all__ = ["Range", "LifeChoices", "life_choices", "CHOICES", "MAX_TEXT_CHARS", "Life", "SpeakRequest",
           "RecordingRequest", "VideoRequest", "DragRequest", "BoxRequest", "ExpressionRequest",
           "ArticulationRequest", "GazeRequest", "to_settings"]

#: The longest text one Speak may send (characters).
MAX_TEXT_CHARS = 2000


@dataclass(frozen=True)
class Range:
    """A number the page may choose: its default and its bounds, both included."""

    default: float
    low: float
    high: float


@dataclass(frozen=True)
class LifeChoices:
    """What the page may choose for an utterance or the idle face.

    Attributes
    ----------
    voices : tuple of str
        The voices the page offers; the first is the default.
    coarticulation : tuple of str
        The coarticulation methods; the first is the default.
    ranges : dict of str to Range
        ``rate``, ``strength`` (of the emotion), ``head`` (motion) and ``jitter`` (px).
    voice_labels : dict of str to str
        What the page shows for each voice: who it sounds like and whether it is cleared for commercial use.
    voice_groups : tuple of (str, str, tuple of str)
        The chooser's groups in order (women, men, children, other): key, title and the voices' names.
    voice_samples : dict of str to str
        The short line each voice says as its sample (``pipeline.voice_groups``).
    """

    voices: tuple[str, ...]
    coarticulation: tuple[str, ...]
    ranges: dict[str, Range]
    voice_labels: dict[str, str]
    voice_groups: tuple[tuple[str, str, tuple[str, ...]], ...]
    voice_samples: dict[str, str]


def _range(cls: type, name: str) -> Range:
    facts = option_of(cls, name)
    return Range(float(default_of(cls, name)), float(facts.low), float(facts.high))


def life_choices() -> LifeChoices:
    """What the page may choose, read from the settings' own declarations (:mod:`imagetalk.options`) and the
    voice registry: the request models and ``/api/info`` read it here, and nothing repeats a default or range.
    """
    default = default_of(pipeline.Settings, "voice")
    # A voice that takes an argument (pool:DIR) would let a browser name a folder on the server.
    named = [spec for spec in pipeline.voices() if not spec.parametric]
    # The default first, then women, men and children, so the list reads by who is speaking.
    ordered = sorted(named, key=lambda spec: (spec.name != default, spec.age == "child", spec.sex != "female"))
    voices = tuple(spec.name for spec in ordered)
    groups = pipeline.voice_groups(ordered)  # by who is speaking; the non-neural voices apart
    listed = [voice for group in groups for voice in group.voices]
    methods = option_of(pipeline.TimingRules, "coarticulation").choices or ()
    method = default_of(pipeline.TimingRules, "coarticulation")
    return LifeChoices(voices=voices, coarticulation=tuple(sorted(methods, key=lambda name: name != method)),
                       ranges={"rate": _range(pipeline.Settings, "rate"),
                               # The page's slider starts at a clear but not full emotion.
                               "strength": Range(0.7, 0.0, 1.0),
                               "head": _range(pipeline.LifeSettings, "head"),
                               "jitter": _range(pipeline.LifeSettings, "jitter_px")},
                       voice_labels={voice.name: voice.label for voice in listed},
                       voice_groups=tuple((group.key, group.title, tuple(v.name for v in group.voices))
                                          for group in groups),
                       voice_samples={voice.name: voice.sample for voice in listed})


CHOICES = life_choices()


def _number(name: str) -> float:
    """A pydantic field for the number ``name`` of :data:`CHOICES` (typed as its default for the class body)."""
    bounds = CHOICES.ranges[name]
    return Field(bounds.default, ge=bounds.low, le=bounds.high, allow_inf_nan=False)


class Life(BaseModel):
    """The switches that shape an utterance or the idle loop (the page's controls)."""

    model_config = ConfigDict(extra="forbid")
    voice: Literal[CHOICES.voices] = CHOICES.voices[0]  # type: ignore[valid-type]
    rate: float = _number("rate")
    emotion: str = ""
    strength: float = _number("strength")
    coarticulation: Literal[CHOICES.coarticulation] = CHOICES.coarticulation[0]  # type: ignore[valid-type]
    blink: bool = True
    head: float = _number("head")
    jitter: float = _number("jitter")
    #: Where the eyes look (``--gaze``); the choices come from the setting's declaration.
    gaze: Literal[option_of(pipeline.LifeSettings, "gaze").choices] = default_of(  # type: ignore[valid-type]
        pipeline.LifeSettings, "gaze")
    #: Pose with the expressions this session edited (off: the packaged ones only).
    my_expressions: bool = True


class SpeakRequest(Life):
    """``POST /speak`` and ``/speak/prepare``: the text and how to say it."""

    text: str = Field(..., max_length=MAX_TEXT_CHARS)
    #: One part holding the whole utterance, made before anything is sent (the path before streaming;
    #: for comparisons).
    whole: bool = False
    #: Make it all afresh, even if its first part was prepared while the text was typed (for comparisons).
    fresh: bool = False


class RecordingRequest(Life):
    """``POST /speak/recording``: how to animate the uploaded recording, and its transcript ("": recognised).

    Sent as the ``request`` field of the form beside the file, as JSON; ``voice`` is only the page's sound
    output, since the recording has its own voice.
    """

    text: str = Field("", max_length=MAX_TEXT_CHARS)


class VideoRequest(BaseModel):
    """``POST /video``: which kept utterance to render, and how to frame it (the page's frame control;
    ``None`` for the default rule)."""

    utt: str = Field(..., max_length=64)
    frame: Literal[option_of(pipeline.Settings, "frame").choices] | None = None  # type: ignore[valid-type]


#: A position in image pixels; far outside any image is refused, not clipped.
Coordinate = Annotated[float, Field(ge=-1e5, le=1e5, allow_inf_nan=False)]


class DragRequest(BaseModel):
    """``POST /mask/drag``: vertex ``index`` to ``(x, y)``; ``commit`` on release, else a preview."""

    index: int = Field(..., ge=0, lt=10_000)
    x: Coordinate
    y: Coordinate
    force: bool = True
    commit: bool = False


class IrisRequest(BaseModel):
    """``POST /mask/iris``: the iris of ``eye`` (0: the mask's right_eye, 1: left_eye) to ``(x, y)`` with radius
    ``r`` (its radius kept if not given); ``commit`` on release, else a preview."""

    eye: int = Field(..., ge=0, le=1)
    x: Coordinate
    y: Coordinate
    r: float | None = Field(None, gt=0, le=10_000)
    commit: bool = False


class BoxRequest(BaseModel):
    """``POST /mask/box``: the face box ``(x, y, w, h)`` in the face's unrolled axes."""

    x: Coordinate
    y: Coordinate
    w: float = Field(..., ge=4.0, le=1e5, allow_inf_nan=False)
    h: float = Field(..., ge=4.0, le=1e5, allow_inf_nan=False)
    commit: bool = False


class FaceRequest(BaseModel):
    """``POST /face``: fit the mask to face ``index`` of the upload's ``faces`` (largest first, as ``--face``)."""

    index: int = Field(..., ge=0, lt=1000)


#: A key frame's gaze, ``(x_deg, y_deg)``; the server holds it inside ``GAZE_MAX_DEG`` (``/api/info``: ``gaze``).
KeyGaze = tuple[Annotated[float, Field(ge=-90.0, le=90.0, allow_inf_nan=False)],
                Annotated[float, Field(ge=-90.0, le=90.0, allow_inf_nan=False)]]


class ArticulationRequest(BaseModel):
    """``POST /expression/{name}/mouth``: the articulation parameters (``pipeline.ARTICULATION``) by name, and
    the gaze the key frame is shown with (its saved one if ``None``)."""

    params: dict[str, float] = Field(default_factory=dict, max_length=32)
    gaze: KeyGaze | None = None


class ExpressionRequest(BaseModel):
    """``POST /expression/{name}``: every mask vertex of the edited key frame, in image pixels, and where it
    turns the eyes (``(x_deg, y_deg)``; ``None`` keeps the gaze it has)."""

    vertices: list[tuple[Coordinate, Coordinate]] = Field(..., max_length=10_000)
    gaze: KeyGaze | None = None


class GazeRequest(BaseModel):
    """``POST /expression/{name}/gaze``: the key frame shown turning the eyes ``(x, y)`` degrees (nothing kept)."""

    x: float = Field(..., ge=-90.0, le=90.0, allow_inf_nan=False)
    y: float = Field(..., ge=-90.0, le=90.0, allow_inf_nan=False)


def to_settings(life: Life, fps: int) -> pipeline.Settings:
    """The pipeline's settings for ``life`` at ``fps`` frames per second.

    Raises
    ------
    SettingsError
        For what the models let through but the pipeline refuses (an unknown emotion); answered 400.
    """
    try:
        return pipeline.Settings(
            fps=fps, voice=life.voice, rate=life.rate,
            timing=pipeline.TimingRules(coarticulation=life.coarticulation),
            life=pipeline.LifeSettings(blink=life.blink, head=life.head, jitter_px=life.jitter, gaze=life.gaze),
            emotions=((life.emotion, life.strength),) if life.emotion else ())
    except ValueError as error:  # SettingsError is an ImageTalkError already; the inner dataclasses raise ValueError
        raise SettingsError(str(error)) from None
