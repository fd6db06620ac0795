"""Emotions held under the speech (paper §2.1: horror, happy, sad, anger; we add surprise)."""

from __future__ import annotations

from collections.abc import Sequence

from imagetalk.types import EmotionSegment

__all__ = ["EMOTIONS", "parse_emotion", "emotion_weights", "FADE_S"]

EMOTIONS: tuple[str, ...] = ("happy", "sad", "anger", "horror", "surprise")
#: An emotion fades in and out over this long, so a change between sentences is a morph, not a jump.
FADE_S = 0.3


def parse_emotion(spec: str) -> tuple[str, float]:
    """Read ``NAME`` or ``NAME:STRENGTH``, as given to ``--emotion``.

    Examples
    --------
    >>> parse_emotion("happy:0.5")
    ('happy', 0.5)
    >>> parse_emotion("sad")
    ('sad', 1.0)
    """
    name, _, strength_text = spec.partition(":")
    name = name.strip().lower()
    if name not in EMOTIONS:
        raise ValueError(f"unknown emotion {name!r}; use one of {', '.join(EMOTIONS)}, optionally with "
                         ":STRENGTH from 0 to 1 (e.g. happy:0.6)")
    try:
        strength = float(strength_text) if strength_text else 1.0
    except ValueError:
        raise ValueError(f"emotion strength {strength_text!r} is not a number; use 0 to 1 (e.g. {name}:0.6)"
                         ) from None
    if not 0.0 <= strength <= 1.0:
        raise ValueError(f"emotion strength {strength} is out of range; use 0 to 1 (e.g. {name}:0.6)")
    return name, strength


def emotion_weights(segments: Sequence[EmotionSegment], time_s: float) -> dict[str, float]:
    """Weight of each emotion at ``time_s``, fading in and out at each segment's ends.

    Examples
    --------
    >>> emotion_weights([EmotionSegment(0.0, 2.0, "happy", 0.8)], 1.0)
    {'happy': 0.8}
    """
    weights: dict[str, float] = {}
    for segment in segments:
        if not segment.start_s <= time_s <= segment.end_s:
            continue
        # A segment that starts at 0 is already there when the video begins.
        fade_in = 1.0 if segment.start_s <= 0 else min(1.0, (time_s - segment.start_s) / FADE_S)
        fade_out = min(1.0, (segment.end_s - time_s) / FADE_S) if segment.end_s < float("inf") else 1.0
        weight = segment.strength * max(0.0, min(fade_in, fade_out))
        if weight > 0:
            weights[segment.name] = weights.get(segment.name, 0.0) + weight
    return weights
