"""Time-driven interpolation between key frames (paper §2.2).

Expression A is reached at time A and expression B at time B. At time I in
between, ``ExpressionI = alpha * ExpressionA + beta * ExpressionB`` with
``alpha = (B - I) / (B - A)`` and ``beta = (I - A) / (B - A)``.
"""

from __future__ import annotations

import bisect
import itertools
import operator

import numpy as np

from imagetalk.types import ExpressionPool, Timeline

__all__ = ["mouth_weights", "blend_offsets", "ease", "tongue_at", "TONGUE_TIP_INITIALS"]


#: Initials made with the tongue's tip on the ridge behind the upper teeth: the tongue shows forward.
TONGUE_TIP_INITIALS = frozenset("dtnl")


def _tongue_spans(spoken: str, start_s: float, end_s: float) -> list[tuple[float, float, float]]:
    """(rise, peak, fall) times at which a syllable's tongue tip comes forward: its initial, its final -n."""
    syllable = spoken.rstrip("012345")
    length = max(end_s - start_s, 1e-3)
    spans = []
    # A syllabic n (嗯) or ng is a nasal without a tip closure worth showing at its start.
    if syllable[:1] in TONGUE_TIP_INITIALS and syllable not in ("n", "ng"):
        # The tip is up while the consonant is made, around the sound's onset, and down as the vowel opens.
        spans.append((start_s - 0.2 * length, start_s, start_s + 0.3 * length))
    if syllable.endswith("n") and not syllable.endswith("ng") and len(syllable) > 1:
        spans.append((start_s + 0.45 * length, start_s + 0.75 * length, end_s + 0.1 * length))
    return spans


def tongue_at(timeline: Timeline, time_s: float) -> float:
    """How far the tongue's tip has come forward at ``time_s``: 1 on l, n, d, t and a final -n, else 0.

    A pure function of the timeline's syllables, as the mouth weights are of its keys, so every front
    end draws the same tongue for the same timeline.

    Examples
    --------
    >>> from imagetalk.types import TimedSyllable, Timeline
    >>> tl = Timeline(1.0, (), syllables=(TimedSyllable("大", "da4", 0.5, 0.7, ("open",)),))
    >>> tongue_at(tl, 0.5), tongue_at(tl, 0.2)
    (1.0, 0.0)
    """
    rises, spans, latest_fall = _all_tongue_spans(timeline)
    best = 0.0
    # The spans that rose before now, latest first, back to where none rising earlier falls after now.
    index = bisect.bisect_left(rises, time_s) - 1
    while index >= 0 and latest_fall[index] > time_s:
        rise, peak, fall = spans[index]
        if rise < time_s < fall:
            side = (time_s - rise) / (peak - rise) if time_s <= peak else (fall - time_s) / (fall - peak)
            best = max(best, ease(min(max(side, 0.0), 1.0)))
        index -= 1
    return best


def _all_tongue_spans(timeline: Timeline) -> tuple[list[float], list[tuple[float, float, float]], list[float]]:
    """Every (rise, peak, fall) of the timeline's syllables sorted by rise, the rises, and the latest fall of
    each span and all before it (so a search back from now may stop where that is past).

    Made on the timeline's first frame and kept with it (a timeline is frozen; kept in its ``__dict__`` as
    ``functools.cached_property`` keeps a value): every frame had searched all the syllables, which grew
    with the text.
    """
    made = timeline.__dict__.get("_tongue_spans")
    if made is None:
        spans = sorted(span for syllable in timeline.syllables
                       for span in _tongue_spans(syllable.spoken, syllable.start_s, syllable.end_s))
        latest_fall = list(itertools.accumulate((fall for _rise, _peak, fall in spans), max))
        made = timeline.__dict__.setdefault("_tongue_spans",
                                            ([rise for rise, _peak, _fall in spans], spans, latest_fall))
    return made


#: The sort key of the mouth keys, as ``animate.gaze`` bisects its gaze keys.
_time = operator.attrgetter("time_s")


def ease(fraction: float) -> float:
    """Smoothstep: an optional ease in and out between key frames instead of the linear morph."""
    return fraction * fraction * (3.0 - 2.0 * fraction)


def mouth_weights(timeline: Timeline, time_s: float) -> dict[str, float]:
    """How much of each mouth shape the face shows at ``time_s``.

    Parameters
    ----------
    timeline : Timeline
        Key frames sorted by time.
    time_s : float
        Any time; before the first key or after the last one the nearest key holds.

    Returns
    -------
    dict of str to float
        Shape name to weight; weights of different shapes add up to at most 1.

    Examples
    --------
    >>> from imagetalk.types import MouthKey, Timeline
    >>> tl = Timeline(1.0, (MouthKey(0.0, "rest"), MouthKey(1.0, "open")))
    >>> mouth_weights(tl, 0.25)
    {'rest': 0.75, 'open': 0.25}
    """
    keys = timeline.keys
    if not keys:
        return {"rest": 1.0}
    after = bisect.bisect_right(keys, time_s, key=_time)  # a list of the keys' times cost O(keys) a frame
    if after == 0:
        return {keys[0].shape: keys[0].weight}
    if after == len(keys):
        return {keys[-1].shape: keys[-1].weight}
    key_a, key_b = keys[after - 1], keys[after]
    span = key_b.time_s - key_a.time_s
    beta = (time_s - key_a.time_s) / span if span > 0 else 1.0
    if timeline.ease:
        beta = ease(beta)
    alpha = 1.0 - beta
    weights: dict[str, float] = {}
    for shape, weight in ((key_a.shape, alpha * key_a.weight), (key_b.shape, beta * key_b.weight)):
        if weight > 0:
            weights[shape] = weights.get(shape, 0.0) + weight
    return weights or {"rest": 1.0}


def blend_offsets(pool: ExpressionPool, weights: dict[str, float],
                  lip_pairs: np.ndarray | None = None, closing: frozenset[str] = frozenset(),
                  held: frozenset[str] = frozenset()) -> np.ndarray:
    """The weighted sum of expression offsets, in mask coordinates.

    Parameters
    ----------
    pool : ExpressionPool
        Per-vertex offsets of each expression.
    weights : dict of str to float
        Expression name to weight; names missing from the pool are an error.
    lip_pairs : (P, 2) int array, optional
        Upper and lower inner-lip vertices that meet when the lips close.
    closing : frozenset of str
        Mouth shapes that close the lips (b p m f).
    held : frozenset of str
        Expressions held under the speech (emotions). While a closing shape is
        shown they may move the lips but not part them, so the lips still
        close for b p m while smiling or gaping in horror.

    Returns
    -------
    (V, 2) float array
        Offsets to add to the neutral mask.
    """
    first = next(iter(pool.offsets.values()))
    total = np.zeros_like(first, dtype=np.float64)
    others = np.zeros_like(total)
    closed = min(1.0, sum(weights.get(name, 0.0) for name in closing))
    for name, weight in weights.items():
        if not weight:
            continue
        if closed and lip_pairs is not None and name in held:
            others += weight * pool.offsets[name]
        else:
            total += weight * pool.offsets[name]
    if closed and lip_pairs is not None:
        # Keep what the other expressions do to both lips together; fade out what parts them.
        upper, lower = lip_pairs[:, 0], lip_pairs[:, 1]
        together = (others[upper] + others[lower]) / 2
        others[upper] = together + (others[upper] - together) * (1 - closed)
        others[lower] = together + (others[lower] - together) * (1 - closed)
    return total + others
