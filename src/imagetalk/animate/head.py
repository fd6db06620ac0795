"""The head pose curve and how it moves the mask (paper §5.3), and how the head goes with the gaze.

Yaw, pitch and roll are degrees (:class:`~imagetalk.types.HeadKey`); :func:`move_head` turns the face in
depth by them, and the eyes counter-rotate against the turn (:func:`eye_direction`).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from imagetalk.animate.gaze import follow_turn_deg, gaze_at
from imagetalk.types import GazeKey, HeadKey, TimedSyllable, Timeline

__all__ = ["HEAD_SAMPLE_HZ", "HEAD_LIMIT_DEG", "head_curve", "head_at", "head_pose", "old_head_degrees", "HeadShape",
           "head_shape", "turn_in_depth", "back_depth", "order_depth", "PIVOT_BEHIND", "SAFE_TURN_DEG", "move_head",
           "head_turn_deg", "eye_direction", "follow_gaze", "Nod", "speech_nods", "add_nods"]

HEAD_SAMPLE_HZ = 20.0
#: How far the head turns at strength 1 (degrees of yaw, pitch and roll, before the speaking boost).
_YAW_DEG, _PITCH_DEG, _ROLL_DEG = 4.0, 1.5, 1.5
#: Old timeline files' unitless poses: yaw 1 shifted the face's centre 3.5 % of its half width (2.0°),
#: pitch 1 2.5 % (1.4°), roll 1 turned it 0.025 rad.
_OLD_YAW_SHIFT, _OLD_PITCH_SHIFT, _OLD_ROLL_RAD = 0.035, 0.025, 0.025
_SPEAKING_BOOST = 1.5  # the head is livelier while speaking
# Gaze shifts of 15° or more bring the head 15 % of the way with them.
_FOLLOW_DEG, _FOLLOW_SHARE = 15.0, 0.15
#: The bound on a pose's yaw and pitch, degrees: beyond :data:`SAFE_TURN_DEG` the far side would show its back.
HEAD_LIMIT_DEG = 14.0
#: The head turns about a point this many face widths behind the nose tip (about the neck's top).
PIVOT_BEHIND = 0.7
#: Turns up to this yaw and pitch (degrees) fold no triangle of the face (:func:`head_shape`).
SAFE_TURN_DEG = (14.0, 10.0)
#: Nods at head strength 1, degrees down: talking people nod 3-7° (Ishi et al. 2014).
_NOD_DEG = (3.0, 7.0)
#: A nod goes down in 0.2 s and comes back in 0.3 s, deepest a third of the way into its syllable.
_NOD_DOWN_S, _NOD_UP_S, _NOD_AT = 0.2, 0.3, 1.0 / 3.0
#: Phrase-final syllables nod with this chance, stressed ones with the second; nods are at least 0.9 s apart.
_NOD_CHANCE_FINAL, _NOD_CHANCE_STRESSED, _NOD_CLEAR_S = 0.8, 0.45, 0.9
#: A full-tone syllable this much longer than the median of the eight before it is stressed (Mandarin
#: stress shows as length); the window looks back only, so later speech cannot change earlier nods.
_STRESS_LENGTH, _STRESS_WINDOW = 1.25, 8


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
        0 keeps the head still; 1 turns it up to about ±4° of yaw, ±1.5° of pitch and ±1.5° of roll, 2 twice.
    speaking_s : sequence of (float, float)
        Spans of speech, during which the motion grows by half.

    Returns
    -------
    tuple of HeadKey
        Samples at :data:`HEAD_SAMPLE_HZ`, degrees, each within its axis's amplitude times ``strength * 1.5``.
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
    values = waves * (strength * lively)[:, None] * np.array([_YAW_DEG, _PITCH_DEG, _ROLL_DEG])
    return tuple(HeadKey(float(t), *map(float, v)) for t, v in zip(times, values, strict=True))


def head_at(head: Sequence[HeadKey], time_s: float) -> tuple[float, float, float]:
    """Yaw, pitch and roll (degrees) at ``time_s``, linearly interpolated from the curve."""
    if not head:
        return 0.0, 0.0, 0.0
    a, b, fraction = _neighbours(head, time_s)
    return (a.yaw + (b.yaw - a.yaw) * fraction, a.pitch + (b.pitch - a.pitch) * fraction,
            a.roll + (b.roll - a.roll) * fraction)


def _neighbours(head: Sequence[HeadKey], time_s: float) -> tuple[HeadKey, HeadKey, float]:
    """The evenly sampled curve's keys on either side of ``time_s``, and how far it is from the first to the
    second (held at the ends)."""
    position = (time_s - head[0].time_s) * HEAD_SAMPLE_HZ
    # Plain min and max: np.clip on one number costs ten times as much, and this runs four times a frame.
    index = min(max(math.floor(position), 0), len(head) - 1)
    fraction = float(min(max(position - index, 0.0), 1.0))
    return head[index], head[min(index + 1, len(head) - 1)], fraction


@dataclass(frozen=True, eq=False)
class HeadShape:
    """What a turn in depth needs to know about one face, computed once from its neutral mask.

    Attributes
    ----------
    depth_px : (V,) float array
        Each vertex's distance behind the nose tip's plane, in pixels.
    weight : (V,) float array
        The share of the head's motion each vertex takes: 1 on the face, 0 on the fixed guard ring (the
        hair, ears and neck between them follow the warp's triangles, so the background stays still).
    pivot_px : (3,) float array
        ``x, y, z`` the head turns about: :data:`PIVOT_BEHIND` face widths behind the nose tip.
    centre_px : (2,) float array
        The face's centre, which a roll turns about.
    back_px : float or None
        Where the guard ring lies in the depth order, behind the whole face (:func:`back_depth` of the
        neutral face, set by :func:`head_shape`); None: :func:`order_depth` finds it from the vertices it turns.
    """

    depth_px: np.ndarray
    weight: np.ndarray
    pivot_px: np.ndarray
    centre_px: np.ndarray
    back_px: float | None = None


def head_shape(vertices_px: np.ndarray, depth_px: np.ndarray, moving: np.ndarray, nose_tip: int,
               face_width_px: float, triangles: np.ndarray | None = None,
               poses: Sequence[np.ndarray] = ()) -> HeadShape:
    """The :class:`HeadShape` of a neutral face: its vertices, their depth (pixels) and which of them move.

    With ``triangles``, the depth is flattened where a turn within :data:`SAFE_TURN_DEG` would fold a
    triangle (:func:`_unfold_depth`) of the neutral face or of any of ``poses`` (expressions, ``(V, 2)``
    pixels): a side that faces away shrinks but never shows its back.
    """
    weight = moving.astype(np.float64)
    depth = np.where(moving, depth_px - depth_px[nose_tip], 0.0)
    pivot = np.array([*vertices_px[nose_tip], PIVOT_BEHIND * face_width_px])
    shape = HeadShape(depth, weight, pivot, vertices_px[moving].mean(axis=0))
    if triangles is not None:
        depth = _unfold_depth([vertices_px, *poses], shape, np.asarray(triangles))
        shape = HeadShape(depth, weight, pivot, shape.centre_px)
    return dataclasses.replace(shape, back_px=back_depth(vertices_px, shape))


def _areas(vertices: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Twice each triangle's area, positive for the mask's counter-clockwise triangles (y down)."""
    a, b, c = vertices[triangles[:, 0]], vertices[triangles[:, 1]], vertices[triangles[:, 2]]
    return (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]) - (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1])


def _unfold_depth(faces: Sequence[np.ndarray], shape: HeadShape, triangles: np.ndarray, rounds: int = 300
                  ) -> np.ndarray:
    """The depth with every triangle that a turn within :data:`SAFE_TURN_DEG` folds made flatter.

    A triangle folds when the turn shows its back: its slope in depth exceeds what the turn allows.
    Each round pulls the depth of the folded triangles' vertices a third of the way to each
    triangle's mean, over a grid of yaws and pitches to the limits (the projected area is a sinusoid in
    each angle, positive on one interval, so the grid's corners and middles bound it). A flat face
    never folds, so this ends; most of the face keeps its depth, the steep rims and the nose's sides
    lose some.
    """
    depth = shape.depth_px.copy()
    checked = []
    for vertices in faces:
        neutral = _areas(vertices, triangles)
        checked.append(neutral > 1e-9 * max(float(neutral.max()), 1e-9))
    yaw_max, pitch_max = SAFE_TURN_DEG
    poses = [(y, p) for y in np.linspace(-yaw_max, yaw_max, 5) for p in np.linspace(-pitch_max, pitch_max, 5)
             if y or p]
    for _ in range(rounds):
        trial = HeadShape(depth, shape.weight, shape.pivot_px, shape.centre_px)
        folded = np.zeros(len(triangles), bool)
        for vertices, check in zip(faces, checked, strict=True):
            for yaw, pitch in poses:
                folded |= check & (_areas(turn_in_depth(vertices, trial, yaw, pitch)[0], triangles) <= 0)
        if not folded.any():
            break
        pull = np.zeros_like(depth)
        count = np.zeros_like(depth)
        corners = triangles[folded]
        means = depth[corners].mean(axis=1, keepdims=True)
        np.add.at(pull, corners, np.broadcast_to(means, corners.shape) - depth[corners])
        np.add.at(count, corners, 1.0)
        depth += np.where(count > 0, pull / np.maximum(count, 1.0), 0.0) / 3.0 * shape.weight
    return depth


def turn_in_depth(vertices: np.ndarray, shape: HeadShape, yaw_deg: float, pitch_deg: float
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Vertices turned in 3D about the pivot by yaw then pitch and projected orthographically.

    Yaw turns the face towards the image's right, pitch down (the nose moves down in the picture).
    Returns the projected ``(V, 2)`` vertices and each one's depth after the turn (``(V,)``, pixels,
    larger is farther), the guard ring's unchanged.
    """
    yaw, pitch = math.radians(yaw_deg), math.radians(pitch_deg)
    x, y = vertices[:, 0] - shape.pivot_px[0], vertices[:, 1] - shape.pivot_px[1]
    z = shape.depth_px - shape.pivot_px[2]
    x, z = x * math.cos(yaw) - z * math.sin(yaw), x * math.sin(yaw) + z * math.cos(yaw)
    y, z = y * math.cos(pitch) - z * math.sin(pitch), y * math.sin(pitch) + z * math.cos(pitch)
    turned = np.stack([x + shape.pivot_px[0], y + shape.pivot_px[1]], axis=1)
    weight = shape.weight[:, None]
    return vertices + weight * (turned - vertices), shape.depth_px + shape.weight * (z + shape.pivot_px[2]
                                                                                     - shape.depth_px)


def back_depth(vertices: np.ndarray, shape: HeadShape) -> float:
    """A depth behind every face vertex under any turn (pixels): the pivot's depth plus the face's farthest
    vertex's distance from the pivot in 3D (a turn about the pivot keeps that distance)."""
    face = shape.weight > 0
    if not face.any():
        return float(shape.pivot_px[2])
    offsets = np.column_stack([vertices[face] - shape.pivot_px[:2], shape.depth_px[face] - shape.pivot_px[2]])
    return float(shape.pivot_px[2] + np.sqrt((offsets**2).sum(axis=1)).max())


def order_depth(vertices: np.ndarray, shape: HeadShape, yaw_deg: float, pitch_deg: float) -> np.ndarray:
    """Each vertex's depth after a turn (pixels, larger is farther), for drawing the nearer surface on top.

    :func:`turn_in_depth`'s depth on the face (computed alone: this runs every frame). The fixed guard
    ring (weight 0) stands for the hair and the background around the head, so it lies at
    ``shape.back_px`` (:func:`back_depth` of ``vertices`` if None), behind the whole face, not level with
    the nose tip (its depth 0); fractional weights go between the two. The web page's vertex shader
    (``gl.js``) computes the same.
    """
    back = back_depth(vertices, shape) if shape.back_px is None else shape.back_px
    yaw, pitch = math.radians(yaw_deg), math.radians(pitch_deg)
    pivot = shape.pivot_px
    z = (vertices[:, 0] - pivot[0]) * math.sin(yaw) + (shape.depth_px - pivot[2]) * math.cos(yaw)
    z = (vertices[:, 1] - pivot[1]) * math.sin(pitch) + z * math.cos(pitch)
    turned = shape.depth_px + shape.weight * (z + pivot[2] - shape.depth_px)
    return turned + (1.0 - shape.weight) * (back - turned)


def move_head(vertices: np.ndarray, shape: HeadShape, pose: Sequence[float]) -> np.ndarray:
    """The head's motion of the posed mask: a turn in depth, then a roll and a shift in the picture.

    Parameters
    ----------
    vertices : (V, 2) float array
        Posed vertices in pixels.
    shape : HeadShape
        The face's depth and pivot (:func:`head_shape`).
    pose : (yaw_deg, pitch_deg, roll_deg[, x_px, y_px])
        From :func:`head_pose`. Roll turns the face clockwise in the picture about its centre.

    Returns
    -------
    (V, 2) float array
        The guard ring does not move; vertices between it and the face take their share (``shape.weight``).
    """
    yaw, pitch, roll, *shift = (*pose, 0.0, 0.0)[:5]
    if yaw == pitch == roll == shift[0] == shift[1] == 0:
        return vertices
    moved = turn_in_depth(vertices, shape, yaw, pitch)[0] if yaw or pitch else vertices
    angle = math.radians(roll)
    rotation = np.array([[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]])
    rolled = shape.centre_px + (moved - shape.centre_px) @ rotation.T + np.array(shift)
    return moved + shape.weight[:, None] * (rolled - moved)


def head_pose(head: Sequence[HeadKey], time_s: float) -> tuple[float, float, float, float, float]:
    """The pose :func:`move_head` takes at ``time_s``: yaw, pitch and roll in degrees, then the shift (pixels)."""
    if not head:
        return 0.0, 0.0, 0.0, 0.0, 0.0
    a, b, fraction = _neighbours(head, time_s)
    return (a.yaw + (b.yaw - a.yaw) * fraction, a.pitch + (b.pitch - a.pitch) * fraction,
            a.roll + (b.roll - a.roll) * fraction, a.x + (b.x - a.x) * fraction, a.y + (b.y - a.y) * fraction)


def old_head_degrees(yaw: float, pitch: float, roll: float) -> tuple[float, float, float]:
    """An old timeline file's unitless pose in degrees (yaw 1 was 2.0°, pitch 1 1.4°, roll 1 1.43°)."""
    return (math.degrees(math.asin(max(-1.0, min(1.0, yaw * _OLD_YAW_SHIFT)))),
            math.degrees(math.asin(max(-1.0, min(1.0, pitch * _OLD_PITCH_SHIFT)))),
            math.degrees(roll * _OLD_ROLL_RAD))


def head_turn_deg(yaw: float, pitch: float) -> tuple[float, float]:
    """The head's turn in the eyes' axes (x right, y up, degrees) for a pose's yaw and pitch (pitch is down)."""
    return yaw, -pitch


def eye_direction(timeline: Timeline, time_s: float) -> tuple[float, float]:
    """Where the eyes turn in the head at ``time_s``: the gaze minus the head's turn, in degrees.

    The gaze (``timeline.gaze``) is a direction in the world, relative to the camera; when the head
    turns, the eyes counter-rotate to keep it (the vestibulo-ocular reflex). The head's turn is
    :func:`head_turn_deg` of :func:`head_at`. An empty gaze (``--gaze off``) keeps the eyes fixed in
    the face: ``(0, 0)``. Cheap enough to call per frame: two bisections, no arrays.

    Parameters
    ----------
    timeline : Timeline
    time_s : float

    Returns
    -------
    (float, float)
        ``x_deg`` towards the image's right, ``y_deg`` up, from looking straight out of the face.

    Examples
    --------
    >>> from imagetalk.types import GazeKey, HeadKey, MouthKey
    >>> head = (HeadKey(0.0, 1.0, 0.0, 0.0),)
    >>> x, y = eye_direction(Timeline(1.0, (MouthKey(0.0, "rest"),), head=head, gaze=(GazeKey(0.0, 5.0, 0.0),)), 0.5)
    >>> x, y
    (4.0, 0.0)
    """
    if not timeline.gaze:
        return 0.0, 0.0
    x, y = gaze_at(timeline.gaze, time_s)
    yaw, pitch, _roll = head_at(timeline.head, time_s)
    head_x, head_y = head_turn_deg(yaw, pitch)
    return x - head_x, y - head_y


def follow_gaze(head: tuple[HeadKey, ...], gaze: Sequence[GazeKey], strength: float) -> tuple[HeadKey, ...]:
    """The head curve with the small turns that go with large gaze shifts added in.

    A gaze shift of 15° or more turns the head 15 % of the way with it, at head strength 1 or more (less
    at a weaker strength; none at 0, or with no curve): about 3° for a 20° glance. The sum stays within
    :data:`SAFE_TURN_DEG`.
    """
    if not head or not gaze:
        return head
    values = np.array([[k.time_s, k.yaw, k.pitch, k.roll, k.x, k.y] for k in head])
    turn = follow_turn_deg(gaze, values[:, 0], _FOLLOW_DEG, _FOLLOW_SHARE * min(1.0, strength))
    values[:, 1] += turn[:, 0]
    values[:, 2] -= turn[:, 1]
    values[:, 1:3] = np.clip(values[:, 1:3], -np.array(SAFE_TURN_DEG), SAFE_TURN_DEG)
    return tuple(HeadKey(*map(float, row)) for row in values)


@dataclass(frozen=True)
class Nod:
    """A nod of the head: down by ``depth_deg`` at strength 1, deepest at ``time_s``.

    Attributes
    ----------
    time_s : float
        When the head is lowest.
    depth_deg : float
        How far it goes down, degrees of pitch, at head strength 1.
    final : bool
        On a phrase's last syllable (else on a stressed one).
    """

    time_s: float
    depth_deg: float
    final: bool


def speech_nods(syllables: Sequence[TimedSyllable], phrase_ends_s: Sequence[float], seed: int) -> tuple[Nod, ...]:
    """The nods that go with the speech: on phrase-final syllables and on stressed ones.

    A syllable ending where a phrase ends nods with chance 0.8, a stressed one (full tone, at least
    1.25 times the median length of the eight syllables before it) with chance 0.45; no two nods are
    closer than 0.9 s. Each is 3-7° deep, seeded, deepest a third of the way into its syllable.
    One random draw per syllable, in order, and no look ahead: a longer utterance keeps the nods of
    its beginning.

    Parameters
    ----------
    syllables : sequence of TimedSyllable
        In time order.
    phrase_ends_s : sequence of float
        Where phrases end (:func:`imagetalk.animate.life.phrase_spans`).
    seed : int

    Returns
    -------
    tuple of Nod
    """
    rng = np.random.default_rng([seed, 29])
    draws = rng.random((len(syllables), 2))
    ends = np.asarray(sorted(phrase_ends_s), np.float64)
    lengths = [s.end_s - s.start_s for s in syllables]
    nods: list[Nod] = []
    for index, (syllable, (chance, depth)) in enumerate(zip(syllables, draws, strict=True)):
        final = bool(len(ends)) and bool(np.min(np.abs(ends - syllable.end_s)) < 1e-6)
        before = lengths[max(0, index - _STRESS_WINDOW):index]
        stressed = (not syllable.spoken.endswith("5") and len(before) >= 2
                    and lengths[index] >= _STRESS_LENGTH * float(np.median(before)))
        wanted = _NOD_CHANCE_FINAL if final else _NOD_CHANCE_STRESSED if stressed else 0.0
        at = syllable.start_s + _NOD_AT * lengths[index]
        if chance < wanted and (not nods or at - nods[-1].time_s >= _NOD_CLEAR_S):
            nods.append(Nod(float(at), float(_NOD_DEG[0] + (_NOD_DEG[1] - _NOD_DEG[0]) * depth), final))
    return tuple(nods)


def _nod_shape(times: np.ndarray, at: float) -> np.ndarray:
    """0 to 1: down in :data:`_NOD_DOWN_S` to 1 at ``at``, back up in :data:`_NOD_UP_S` (raised cosines)."""
    u = times - at
    down = np.sin(0.5 * math.pi * np.clip(1.0 + u / _NOD_DOWN_S, 0.0, 1.0)) ** 2
    up = np.cos(0.5 * math.pi * np.clip(u / _NOD_UP_S, 0.0, 1.0)) ** 2
    return np.where(u < 0, down, up) * ((u > -_NOD_DOWN_S) & (u < _NOD_UP_S))


def add_nods(head: tuple[HeadKey, ...], nods: Sequence[Nod], strength: float) -> tuple[HeadKey, ...]:
    """The head curve with its nods added to the pitch, each ``strength`` times as deep, the pitch kept
    within :data:`SAFE_TURN_DEG`. No curve (strength 0) stays none."""
    if not head or not nods or strength <= 0:
        return head
    times = np.array([k.time_s for k in head])
    pitch = np.array([k.pitch for k in head])
    for nod in nods:  # each only over its own half second of the curve, not the whole of a long one
        near = slice(*np.searchsorted(times, [nod.time_s - _NOD_DOWN_S, nod.time_s + _NOD_UP_S]))
        pitch[near] += strength * nod.depth_deg * _nod_shape(times[near], nod.time_s)
    pitch = np.clip(pitch, -SAFE_TURN_DEG[1], SAFE_TURN_DEG[1])
    return tuple(dataclasses.replace(k, pitch=float(p)) for k, p in zip(head, pitch, strict=True))
