"""What makes a still face look alive (paper §5.3-§5.5): blinking, head motion, perturbation.

The schedule (blink times, the head pose curve) is made once and stored in the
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

from imagetalk.options import check_options, option
from imagetalk.types import HeadKey, Timeline

__all__ = ["LifeSettings", "add_life", "blink_times", "blink_weight", "head_curve", "head_at", "head_depth",
           "move_head",
           "perturb", "HEAD_SAMPLE_HZ"]

_BLINK_CLOSE_S = 0.06  # lids close fast ...
_BLINK_OPEN_S = 0.10  # ... and open more slowly; a blink lasts 100-200 ms (paper §5.4)
_DOUBLE_BLINK_CHANCE = 0.15
#: How long one blink acts on the lids, from its start.
BLINK_S = _BLINK_CLOSE_S + _BLINK_OPEN_S
HEAD_SAMPLE_HZ = 20.0
#: How far the head moves at strength 1, as fractions of the face's half width.
_YAW_SHIFT, _PITCH_SHIFT, _ROLL_RAD = 0.035, 0.025, 0.025
_SPEAKING_BOOST = 1.5  # the head is livelier while speaking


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
    """

    blink: bool = option(True, "keep the eyes open", flag="--no-blink", invert=True)
    head: float = option(1.0, "head motion strength (0 keeps the head still)", flag="--head", low=0.0, high=2.0,
                         metavar="0..2")
    jitter_px: float = option(1.0, "perturbation of the mask (paper: 1-3)", flag="--jitter", low=0.0, high=5.0,
                              unit="pixels", metavar="PX")

    def __post_init__(self) -> None:
        check_options(self)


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
    if since < _BLINK_CLOSE_S + _BLINK_OPEN_S:
        return 1.0 - (since - _BLINK_CLOSE_S) / _BLINK_OPEN_S
    return 0.0


def head_curve(duration_s: float, seed: int, strength: float,
               speaking_s: Sequence[tuple[float, float]] = ()) -> tuple[HeadKey, ...]:
    """A smooth random head pose curve, livelier while speaking.

    Parameters
    ----------
    duration_s : float
        Length to cover.
    seed : int
        Same seed, same curve.
    strength : float
        0 keeps the head still; 1 is the usual few pixels.
    speaking_s : sequence of (float, float)
        Spans of speech, during which the motion grows by half.

    Returns
    -------
    tuple of HeadKey
        Samples at :data:`HEAD_SAMPLE_HZ`, each value within ``[-strength * 1.5, strength * 1.5]``.
    """
    if strength <= 0:
        return ()
    rng = np.random.default_rng([seed, 11])
    # Three slow sinusoids per axis with incommensurate periods read as smooth, aimless motion.
    freq = rng.uniform(0.08, 0.45, size=(3, 3))
    phase = rng.uniform(0, 2 * math.pi, size=(3, 3))
    times = np.arange(0.0, duration_s + 1.0 / HEAD_SAMPLE_HZ, 1.0 / HEAD_SAMPLE_HZ)
    waves = np.sin(2 * math.pi * freq[None] * times[:, None, None] + phase[None]).mean(axis=2)
    lively = np.ones_like(times)
    for start, end in speaking_s:
        lively[(times >= start) & (times <= end)] = _SPEAKING_BOOST
    # Ease the liveliness in and out over half a second rather than switching it.
    kernel = np.ones(int(HEAD_SAMPLE_HZ / 2)) / int(HEAD_SAMPLE_HZ / 2)
    lively = np.convolve(np.pad(lively, len(kernel), mode="edge"), kernel, mode="same")[len(kernel):-len(kernel)]
    values = waves * (strength * lively)[:, None]
    return tuple(HeadKey(float(t), *map(float, v)) for t, v in zip(times, values, strict=True))


def head_at(head: Sequence[HeadKey], time_s: float) -> tuple[float, float, float]:
    """Yaw, pitch and roll at ``time_s``, linearly interpolated from the curve."""
    if not head:
        return 0.0, 0.0, 0.0
    position = (time_s - head[0].time_s) * HEAD_SAMPLE_HZ
    index = int(np.clip(math.floor(position), 0, len(head) - 1))
    following = min(index + 1, len(head) - 1)
    fraction = float(np.clip(position - index, 0.0, 1.0))
    a, b = head[index], head[following]
    return (a.yaw + (b.yaw - a.yaw) * fraction, a.pitch + (b.pitch - a.pitch) * fraction,
            a.roll + (b.roll - a.roll) * fraction)


def head_depth(vertices: np.ndarray, centre_px: np.ndarray, radius_px: float) -> np.ndarray:
    """How much each vertex follows a turn: 1 at the centre of the face, down to 0.35 at its rim.

    Parameters
    ----------
    vertices : (N, 2) float array
        Face vertices in pixels (the neutral ones: depth belongs to the face, not the pose).
    centre_px : (2,) float array
    radius_px : float

    Returns
    -------
    (N, 1) float array
    """
    distance = np.linalg.norm(vertices - centre_px, axis=1) / radius_px
    return np.clip(1.0 - 0.45 * distance**2, 0.35, 1.0)[:, None]


def move_head(vertices: np.ndarray, moving: np.ndarray, centre_px: np.ndarray, radius_px: float,
              pose: tuple[float, float, float], depth: np.ndarray | None = None) -> np.ndarray:
    """The paper's linear transform of the mask for head motion (§5.3).

    Vertices shift in one direction, the centre of the face (nearer the
    viewer) more than its rim, which suggests a turn; a small roll rotates
    the face about its centre. The guard ring does not move.

    Parameters
    ----------
    vertices : (V, 2) float array
        Posed vertices in pixels.
    moving : (V,) bool array
        The face vertices (not the guard ring).
    centre_px : (2,) float array
        Centre of the face.
    radius_px : float
        Half the face's width.
    pose : (yaw, pitch, roll)
        From :func:`head_at`.
    depth : (F, 1) float array, optional
        :func:`head_depth` of the moving vertices, computed once per face; by
        default from the vertices given.

    Returns
    -------
    (V, 2) float array
    """
    yaw, pitch, roll = pose
    if yaw == pitch == roll == 0:
        return vertices
    moved = vertices.copy()
    face = vertices[moving]
    if depth is None:
        depth = head_depth(face, centre_px, radius_px)
    shift = np.array([yaw * _YAW_SHIFT, pitch * _PITCH_SHIFT]) * radius_px
    angle = roll * _ROLL_RAD
    rotation = np.array([[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]])
    moved[moving] = centre_px + (face - centre_px) @ rotation.T + shift * depth
    return moved


@functools.lru_cache(maxsize=16)
def _jitter_pattern(seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Frequencies, phases and spatial waves of the perturbation, drawn once per seed."""
    rng = np.random.default_rng([seed, 13])
    return (rng.uniform(0.3, 1.2, size=(2, 3)), rng.uniform(0, 2 * math.pi, size=(2, 3)),
            rng.uniform(1.0, 3.0, size=(2, 3, 2)))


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
        moved[moving, axis] += jitter_px * np.sin(angle).mean(axis=1)
    return moved


def add_life(timeline: Timeline, settings: LifeSettings, seed: int) -> Timeline:
    """The timeline with its blinks, head pose curve and perturbation filled in."""
    speaking = [(s.start_s, s.end_s) for s in timeline.syllables]
    return dataclasses.replace(
        timeline,
        blinks_s=tuple(float(t) for t in blink_times(timeline.duration_s, seed)) if settings.blink else (),
        head=head_curve(timeline.duration_s, seed, settings.head, speaking),
        jitter_px=settings.jitter_px,
        seed=seed,
    )
