"""Time-driven interpolation between key frames (paper §2.2).

Expression A is reached at time A and expression B at time B. At time I in
between, ``ExpressionI = alpha * ExpressionA + beta * ExpressionB`` with
``alpha = (B - I) / (B - A)`` and ``beta = (I - A) / (B - A)``.
"""

from __future__ import annotations

import bisect

import numpy as np

from imagetalk.types import ExpressionPool, Timeline

__all__ = ["mouth_weights", "blend_offsets", "ease"]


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
    times = [k.time_s for k in keys]
    after = bisect.bisect_right(times, time_s)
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
