"""Time-driven interpolation between key frames (paper §2.2).

Expression A is reached at time A and expression B at time B. At time I in
between, ``ExpressionI = alpha * ExpressionA + beta * ExpressionB`` with
``alpha = (B - I) / (B - A)`` and ``beta = (I - A) / (B - A)``.
"""

from __future__ import annotations

import bisect

import numpy as np

from imagetalk.types import ExpressionPool, Timeline

__all__ = ["mouth_weights", "blend_offsets"]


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
    alpha = 1.0 - beta
    weights: dict[str, float] = {}
    for shape, weight in ((key_a.shape, alpha * key_a.weight), (key_b.shape, beta * key_b.weight)):
        if weight > 0:
            weights[shape] = weights.get(shape, 0.0) + weight
    return weights or {"rest": 1.0}


def blend_offsets(pool: ExpressionPool, weights: dict[str, float]) -> np.ndarray:
    """The weighted sum of expression offsets, in mask coordinates.

    Parameters
    ----------
    pool : ExpressionPool
        Per-vertex offsets of each expression.
    weights : dict of str to float
        Expression name to weight; names missing from the pool are an error.

    Returns
    -------
    (V, 2) float array
        Offsets to add to the neutral mask.
    """
    first = next(iter(pool.offsets.values()))
    total = np.zeros_like(first, dtype=np.float64)
    for name, weight in weights.items():
        if weight:
            total += weight * pool.offsets[name]
    return total
