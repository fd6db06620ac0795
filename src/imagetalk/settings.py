"""What a user can choose about one utterance: the only copy of each default, range and help.

The command line (``imagetalk say --help``) and the web app's request model are generated from the
field metadata declared here and in :class:`~imagetalk.animate.life.LifeSettings` and
:class:`~imagetalk.animate.timing.TimingRules` (see :mod:`imagetalk.options`). This module is light
to import, so ``--help`` does not load the pipeline.
"""

from __future__ import annotations

from dataclasses import dataclass

from imagetalk.animate.emotion import EMOTIONS, parse_emotion
from imagetalk.animate.life import LifeSettings, parse_look, parse_pose
from imagetalk.animate.timing import TimingRules
from imagetalk.errors import SettingsError
from imagetalk.options import check_options, option
from imagetalk.speech import DEFAULT_VOICE, check_voice_name

__all__ = ["Settings", "LifeSettings", "TimingRules", "EMOTIONS", "parse_emotions", "VIDEO_LEAD_S", "PLAYBACK_LEAD_S",
           "TAIL_S", "LIVE_FPS", "LIVE_SIZE_PX", "FRAMINGS", "parse_look", "parse_pose"]

#: Silence before a video's speech: the mouth takes its first shape before the first sound (paper §4.1, rule 1).
VIDEO_LEAD_S = 0.25
#: The longest silence before speech that plays at once (the web page, the live window): as much as the first
#: syllable needs (``pipeline.lead_for``), no more.
PLAYBACK_LEAD_S = 0.1
#: Silence after the speech, in which the mouth closes again.
TAIL_S = 0.35
#: The live window's own frame rate and face size (a smooth 60 fps, at a size that leaves room on the screen).
LIVE_FPS = 60
LIVE_SIZE_PX = 512
#: How a video frames the picture: head and neck, head and shoulders, the whole image (``view.frame_box``).
FRAMINGS = ("face", "bust", "full")


@dataclass(frozen=True)
class Settings:
    """Everything a user can choose about one utterance; the only copy of each default.

    Attributes
    ----------
    fps : int
        Video frames per second.
    size : int or None
        Long side of the output in pixels; ``None`` keeps the image's size (at most 1920).
    voice : str
        ``"neural"`` (natural, the default), ``"espeak"`` (fast) or ``"pool:DIR"``; see ``imagetalk voices``.
    rate : float
        Speaking rate, 1.0 is normal.
    timing : TimingRules
        The paper's b and c, and the coarticulation method.
    life : LifeSettings
        Blinking, head motion, perturbation and gaze.
    emotions : tuple of (str, float)
        Emotions and strengths held under the speech, one per sentence; the
        last one holds for the rest. Empty for none.
    ease : bool
        Ease in and out between key frames instead of the paper's linear morph.
    frame : str or None
        The crop: ``"face"`` (head and neck), ``"bust"`` (head and shoulders) or ``"full"`` (the
        whole image); ``None`` chooses by the face's share of the image (``view.default_framing``).
    """

    fps: int = option(30, "frames per second", flag="--fps", low=1, high=120)
    size: int | None = option(None, "long side of the video in pixels (default: the image's own, at most 1920)",
                              flag="--size", low=32, high=4096, unit="pixels", metavar="PX")
    voice: str = option(DEFAULT_VOICE, "the voice; see 'imagetalk voices'. For commercial work use a Kokoro voice "
                        "(Apache-2.0): zm_yunjian or zm_yunyang (men), zf_xiaobei or zf_xiaoxiao (women); the "
                        "default neural voice's training data is non-commercial", flag="--voice", metavar="NAME")
    rate: float = option(1.0, "speaking rate", flag="--rate", low=0.5, high=2.0)
    timing: TimingRules = option(default_factory=TimingRules, help="the paper's timing rules")
    life: LifeSettings = option(default_factory=LifeSettings, help="blinking, head motion, perturbation and gaze")
    emotions: tuple[tuple[str, float], ...] = option(
        (), "hold an emotion under the speech: happy, sad, anger, horror or surprise, strength 0 to 1 (e.g. "
        "happy:0.6); a comma list gives one per sentence (happy,sad:0.5)", flag="--emotion",
        metavar="NAME[:STRENGTH],...")
    ease: bool = option(False, "ease in and out between mouth key frames instead of the paper's linear morph",
                        flag="--ease")
    frame: str | None = option(None, "crop the video around the face: face (head and neck), bust (head and "
                               "shoulders) or full (the whole image); default: bust when the face is under a "
                               "sixth of the image's height, else full", flag="--frame", choices=FRAMINGS)

    def __post_init__(self) -> None:
        check_options(self)
        for name, _strength in self.emotions:
            if name not in EMOTIONS:
                raise SettingsError(f"unknown emotion {name!r}; use one of {', '.join(EMOTIONS)}")
        check_voice_name(self.voice)


def parse_emotions(spec: str | None) -> tuple[tuple[str, float], ...]:
    """Read ``--emotion``: ``NAME[:STRENGTH]``, or a comma list of them (one per sentence).

    >>> parse_emotions("happy:0.6,sad")
    (('happy', 0.6), ('sad', 1.0))

    Raises
    ------
    SettingsError
        Naming the bad name or strength and the fix.
    """
    if not spec:
        return ()
    try:
        return tuple(parse_emotion(part) for part in spec.split(","))
    except ValueError as error:
        raise SettingsError(f"--emotion: {error}") from None
