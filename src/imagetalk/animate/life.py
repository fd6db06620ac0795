"""What makes a still face look alive (paper §5.3-§5.5): blinking, head motion, perturbation, gaze.

The gaze (:mod:`imagetalk.animate.gaze`) drives the rest a little: blinks cluster at phrase ends and
after large gaze shifts, and the head turns with the largest (:mod:`imagetalk.animate.head`, whose
names are also importable from here).

The schedule (gaze keys, blink times, the head pose curve) is made once and stored in the
:class:`~imagetalk.types.Timeline`; everything at a given time is then a pure
function of the timeline, so frames can be made in any order and a run can be
repeated exactly.
"""

from __future__ import annotations

import bisect
import dataclasses
import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from imagetalk.animate.gaze import GAZE_MODES, check_look, gaze_keys, gaze_shifts
from imagetalk.animate.head import (
    HEAD_SAMPLE_HZ,
    add_nods,
    eye_direction,
    follow_gaze,
    head_at,
    head_curve,
    head_pose,
    head_shape,
    head_turn_deg,
    move_head,
    speech_nods,
)
from imagetalk.errors import SettingsError
from imagetalk.options import check_options, option
from imagetalk.types import HeadKey, Timeline

__all__ = ["LifeSettings", "add_life", "blink_times", "blink_weight", "head_curve", "head_at", "head_pose",
           "head_shape", "move_head", "perturb", "parse_look", "parse_pose", "phrase_spans", "coupled_blinks",
           "head_turn_deg", "eye_direction", "HEAD_SAMPLE_HZ"]

_BLINK_CLOSE_S = 0.045  # lids close fast ...
#: ... stay shut a moment (with the renderer's snap, from 0.92 of the way, a shut span of 45 ms: every video
#: frame rate from 25 fps up shows one shut frame) ...
_BLINK_HOLD_S = 0.035
_BLINK_OPEN_S = 0.08  # ... and open more slowly: 160 ms in all, as the paper's (100-200 ms, §5.4)
_DOUBLE_BLINK_CHANCE = 0.15
#: How long one blink acts on the lids, from its start.
BLINK_S = _BLINK_CLOSE_S + _BLINK_HOLD_S + _BLINK_OPEN_S


@dataclass(frozen=True)
class LifeSettings:
    """Switches and strengths of the life-like motion.

    Attributes
    ----------
    blink : bool
        Semi-periodic eye blinks.
    head : float
        Head motion strength, 0 (still) to 2; 1 is a few pixels of small rotation.
    jitter_px : float
        Amplitude of the smooth perturbation of the control vertices (paper: 1-3 px).
    gaze : {"natural", "camera", "off"}
        Where the eyes look (:func:`imagetalk.animate.gaze.gaze_keys`).
    look : (float, float) or None
        A fixed gaze direction ``(x, y)`` in degrees, right and up positive, instead of the model.
    pose : (float, float, float) or None
        A fixed head pose ``(yaw, pitch, roll)`` in degrees (right, down, clockwise) instead of the head curve.
    """

    blink: bool = option(True, "keep the eyes open", flag="--no-blink", invert=True)
    head: float = option(1.0, "head motion strength (0 keeps the head still)", flag="--head", low=0.0, high=2.0,
                         metavar="0..2")
    jitter_px: float = option(1.0, "perturbation of the mask (paper: 1-3)", flag="--jitter", low=0.0, high=5.0,
                              unit="pixels", metavar="PX")
    gaze: str = option("natural", "where the eyes look: natural (eye contact and glances away, as people do), "
                       "camera (eye contact nearly always) or off (the eyes stay fixed)", flag="--gaze",
                       choices=GAZE_MODES)
    look: tuple[float, float] | None = option(None, "look in a fixed direction instead, in degrees: X right, Y "
                                              "up, within -20..20 and -12..12 (e.g. 10,-5)", flag="--look",
                                              metavar="X,Y")
    pose: tuple[float, float, float] | None = option(None, "hold the head in a fixed pose instead, in degrees: yaw "
                                                     "right, pitch down, roll clockwise, within -12..12, -8..8 "
                                                     "and -10..10 (e.g. 8,2,0)", flag="--pose",
                                                     metavar="YAW,PITCH,ROLL")

    def __post_init__(self) -> None:
        check_options(self)
        problem = check_look(self.look)
        if problem:
            raise SettingsError(f"--look {problem}; e.g. --look 10,-5 looks right and a little down")
        if self.pose is not None:
            limits = (12.0, 8.0, 10.0)
            if len(self.pose) != 3 or not all(math.isfinite(v) and abs(v) <= most
                                              for v, most in zip(self.pose, limits, strict=False)):
                raise SettingsError(f"--pose {','.join(map(str, self.pose))} lies outside -12..12, -8..8, -10..10 "
                                    "degrees; e.g. --pose 8,2,0 turns the face a little to the right")


def parse_look(text: str | None) -> tuple[float, float] | None:
    """Read ``--look X,Y`` (degrees); ``None`` for no value.

    >>> parse_look("10,-5")
    (10.0, -5.0)

    Raises
    ------
    SettingsError
        Naming the value and the form it should take (the range is checked by :class:`LifeSettings`).
    """
    return _degrees(text, "--look", "X,Y", "10,-5")


def parse_pose(text: str | None) -> tuple[float, float, float] | None:
    """Read ``--pose YAW,PITCH,ROLL`` (degrees); ``None`` for no value.

    >>> parse_pose("8,2,0")
    (8.0, 2.0, 0.0)

    Raises
    ------
    SettingsError
        Naming the value and the form it should take (the range is checked by :class:`LifeSettings`).
    """
    return _degrees(text, "--pose", "YAW,PITCH,ROLL", "8,2,0")


def _degrees(text: str | None, flag: str, form: str, example: str) -> tuple[float, ...] | None:
    """``text``'s comma-separated degrees, as many as ``form`` names; ``None`` for no value."""
    if text is None:
        return None
    parts = text.split(",")
    try:
        if len(parts) != form.count(",") + 1:
            raise ValueError
        return tuple(float(part) for part in parts)
    except ValueError:
        raise SettingsError(f"{flag} wants {form} in degrees (e.g. {example}), got {text!r}") from None


def blink_times(duration_s: float, seed: int) -> np.ndarray:
    """Start times of blinks: every 2-6 s, sometimes a quick double blink.

    Examples
    --------
    >>> times = blink_times(60.0, seed=1)
    >>> bool((np.diff(times) > 0.25).all())
    True
    """
    rng = np.random.default_rng([seed, 7])
    times: list[float] = []
    t = rng.uniform(0.8, 2.5)
    while t < duration_s:
        times.append(t)
        if rng.random() < _DOUBLE_BLINK_CHANCE:
            times.append(t + 0.32)
            t += 0.32
        t += rng.uniform(2.0, 6.0)
    return np.array(times)


def blink_weight(blinks_s: Sequence[float], time_s: float) -> float:
    """How closed the eyes are at ``time_s``: 0 open, 1 closed."""
    index = bisect.bisect_right(blinks_s, time_s) - 1
    if index < 0:
        return 0.0
    since = time_s - blinks_s[index]
    if since < _BLINK_CLOSE_S:
        return since / _BLINK_CLOSE_S
    if since < _BLINK_CLOSE_S + _BLINK_HOLD_S:
        return 1.0
    if since < BLINK_S:
        return 1.0 - (since - _BLINK_CLOSE_S - _BLINK_HOLD_S) / _BLINK_OPEN_S
    return 0.0


@functools.lru_cache(maxsize=16)
def _jitter_pattern(seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Frequencies, phases and spatial waves of the perturbation, drawn once per seed (read-only: shared)."""
    rng = np.random.default_rng([seed, 13])
    pattern = (rng.uniform(0.3, 1.2, size=(2, 3)), rng.uniform(0, 2 * math.pi, size=(2, 3)),
               rng.uniform(1.0, 3.0, size=(2, 3, 2)))
    for values in pattern:
        values.flags.writeable = False
    return pattern


def perturb(vertices: np.ndarray, moving: np.ndarray, centre_px: np.ndarray, radius_px: float, time_s: float,
            jitter_px: float, seed: int) -> np.ndarray:
    """Smooth 1-3 px jitter of the control vertices (paper §5.5).

    The jitter is smooth in space as well as in time, so neighbouring vertices
    move together and thin triangles (closed lips, a blinking lid) never cross.
    Each vertex stays within ``jitter_px`` of where it was.
    """
    if jitter_px <= 0:
        return vertices
    freq, phase, wave = _jitter_pattern(seed)
    moved = vertices.copy()
    relative = (vertices[moving] - centre_px) / radius_px
    for axis in range(2):
        angle = phase[axis][None, :] + 2 * math.pi * freq[axis] * time_s + relative @ wave[axis].T
        # The mean over the three waves as np.mean computes it (sum, then divide), without its Python wrapper.
        moved[moving, axis] += jitter_px * (np.sin(angle).sum(axis=1) / angle.shape[1])
    return moved


#: Syllables closer than this belong to one phrase; its end is where a blink is likely.
_PHRASE_GAP_S = 0.15
_TURN_GAP_S = 2.0
# Blinks cluster at phrase ends and come with large gaze shifts (Eyes Alive §4; Evinger et al. 1994): the
# chance and the delay of each. A base blink this close after (or before) one of them is dropped, to keep the
# rate natural.
_PHRASE_BLINK, _SHIFT_BLINK = (0.75, 0.2), (0.6, 0.1)
_SHIFT_BLINK_DEG = 10.0
_CLEAR_S, _CLEAR_BEFORE_S = 1.0, 0.4


def phrase_spans(timeline: Timeline) -> tuple[tuple[float, float], ...]:
    """The spans of speech: syllables closer than 0.15 s joined into phrases."""
    spans: list[tuple[float, float]] = []
    for syllable in timeline.syllables:
        if spans and syllable.start_s - spans[-1][1] < _PHRASE_GAP_S:
            spans[-1] = (spans[-1][0], max(spans[-1][1], syllable.end_s))
        else:
            spans.append((syllable.start_s, syllable.end_s))
    return tuple(spans)


def _turns(phrases: Sequence[tuple[float, float]]) -> list[tuple[float, float]]:
    """Phrases with pauses under 2 s between them joined: a turn of speech, in which the eyes behave as a speaker's."""
    turns: list[tuple[float, float]] = []
    for start, end in phrases:
        if turns and start - turns[-1][1] < _TURN_GAP_S:
            turns[-1] = (turns[-1][0], end)
        else:
            turns.append((start, end))
    return turns


def coupled_blinks(duration_s: float, seed: int, phrase_ends_s: Sequence[float] = (),
                   shifts_s: Sequence[float] = ()) -> np.ndarray:
    """Blink start times: :func:`blink_times`, plus blinks at phrase ends and after large gaze shifts.

    Parameters
    ----------
    duration_s : float
    seed : int
    phrase_ends_s : sequence of float
        Where phrases end; each is followed within 0.2 s by a blink with probability 0.75.
    shifts_s : sequence of float
        Start times of large saccades; each is followed within 0.1 s by a blink with probability 0.6.

    Returns
    -------
    (N,) float array
        Sorted; a base blink within 1 s after a coupled one (or 0.4 s before it) is dropped, so the rate
        stays about one every 2-6 s; no two coupled blinks are closer than 1 s either.
    """
    coupled = []
    for salt, events, (chance, delay) in ((19, phrase_ends_s, _PHRASE_BLINK), (23, shifts_s, _SHIFT_BLINK)):
        rng = np.random.default_rng([seed, salt])  # one stream per kind: the same draws for a longer timeline
        draws = rng.random((len(events), 2))
        coupled += [t + delay * d for t, (c, d) in zip(events, draws, strict=True) if c < chance]
    kept: list[float] = []
    for t in sorted(coupled):
        if t < duration_s and (not kept or t - kept[-1] >= _CLEAR_S):
            kept.append(t)
    base = blink_times(duration_s, seed)
    if kept and len(base):
        # A coupled blink resets the blink clock for the second after it; a random blink just before one is
        # dropped too. Looking back further than that would let speech that comes later (the web page's next
        # part) change blinks well before it.
        near = np.array([-np.inf, *kept, np.inf])
        after = np.searchsorted(near, base, side="right")
        base = base[(base - near[after - 1] >= _CLEAR_S) & (near[after] - base >= _CLEAR_BEFORE_S)]
    return np.sort(np.concatenate([base, kept]))


def add_life(timeline: Timeline, settings: LifeSettings, seed: int) -> Timeline:
    """The timeline with its gaze, blinks, head pose curve and perturbation filled in.

    The gaze uses the talking statistics while speaking (pauses under 2 s included) and the listening ones else
    (:func:`imagetalk.animate.gaze.gaze_keys`). Blinks cluster at phrase ends and after gaze shifts of 10°
    or more (:func:`coupled_blinks`); shifts of 15° or more turn the head a little the same way. The head nods
    on phrase-final and stressed syllables (:func:`imagetalk.animate.head.speech_nods`) over its slow drift.
    """
    speaking = [(s.start_s, s.end_s) for s in timeline.syllables]
    phrases = phrase_spans(timeline)
    gaze = gaze_keys(timeline.duration_s, _turns(phrases), seed, settings.gaze, settings.look)
    big = [shift.start_s for shift in gaze_shifts(gaze, _SHIFT_BLINK_DEG)]
    blinks = coupled_blinks(timeline.duration_s, seed, [end for _start, end in phrases], big)
    if settings.pose is not None:  # held: one key holds for the whole timeline
        head: tuple[HeadKey, ...] = (HeadKey(0.0, *map(float, settings.pose)),)
    else:
        curve = head_curve(timeline.duration_s, seed, settings.head, speaking)
        nods = speech_nods(timeline.syllables, [end for _start, end in phrases], seed)
        head = follow_gaze(add_nods(curve, nods, settings.head), gaze, settings.head)
    return dataclasses.replace(
        timeline,
        blinks_s=tuple(float(t) for t in blinks) if settings.blink else (),
        head=head,
        jitter_px=settings.jitter_px,
        seed=seed,
        gaze=gaze,
    )
