"""Forced alignment of a recording to a reading of its transcript whose syllable times are known.

Our own voice reads the transcript, so every syllable's span in that reading is exact. Both sounds become
cepstra (MFCC 1-10 and their slopes every 10 ms, mean and variance normalised per sound, so a man and a
woman, a phone and a studio, compare), and dynamic time warping finds the path through both that keeps
their spectra closest.
Each syllable's start and end in the reading, carried along the path, are its start and end in the
recording. Then the spans are made to agree with the recording's own silences: a syllable neither starts
nor ends inside a pause the speaker made, and the pauses between syllables are the recording's.

The warping runs coarse to fine, so a long recording costs memory in proportion to its length, not its
square: first on frames of 80 ms within a band round the diagonal, then at 10 ms within 0.15 s of the
coarse path.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numba import njit

__all__ = ["Alignment", "align_spans", "spectra", "warp_path", "levels_db", "HOP_S"]

#: The cepstra's frame step, seconds.
HOP_S = 0.010
_WINDOW_S = 0.025
_MEL_BANDS = 32
_COEFFICIENTS = 10
#: The match looks at the path's tempo over windows of this length (reference frames), every tenth of it.
_TEMPO_WINDOW = 50
#: A window whose tempo is beyond this factor either way is erratic: the words are not the same there.
_TEMPO_LIMIT = 2.0
#: The coarse pass's frames are this many fine ones.
_COARSE = 8
#: The coarse pass's band round the diagonal: this share of the longer sound, at least 3 s.
_BAND_SHARE, _BAND_LEAST_S = 0.25, 3.0
#: The fine pass keeps this close to the coarse path (fine frames).
_CORRIDOR = 15
#: A frame is silent when its level is this far (dB) under the recording's loud frames.
_SILENT_BELOW_DB = 35.0
#: Silences shorter than this are stops and breaths inside speech, not pauses.
_PAUSE_S = 0.12


@dataclass(frozen=True)
class Alignment:
    """Where each item of a reading lies in a recording.

    Attributes
    ----------
    spans_s : tuple of (float, float)
        ``(start_s, end_s)`` of each item in the recording, non-decreasing.
    match : float
        How well the transcript matches the recording, 0 to 1: the share of half-second stretches of the
        reading over which the path keeps a speaking tempo (within half to twice the reading's, the
        recording's pauses left out). The same words gave 0.85-0.96 on our voices, other words 0.32-0.67.
    similarity : float
        The mean cosine similarity of the two sounds' cepstra along the path.
    """

    spans_s: tuple[tuple[float, float], ...]
    match: float
    similarity: float


def spectra(samples: np.ndarray, sample_rate: int) -> np.ndarray:
    """Cepstra of ``samples`` every :data:`HOP_S`: MFCC 1-10 and their slopes, each normalised to zero mean and
    unit variance per sound.

    Chosen by measurement on our two voices reading three sentences (median / 90th percentile error of the
    syllable starts, ms):

    ============  ======  =========  ==========  ===========
    features      across  own, slow  own, noisy  across, noisy
    ============  ======  =========  ==========  ===========
    log-mel 32    49/105  6/23       25/87       104/317
    MFCC 1-13     60/129  8/34       8/39        57/219
    MFCC 1-10 +Δ  59/112  4/11       5/30        52/130
    ============  ======  =========  ==========  ===========

    ("across": one voice's recording aligned with the other's reading; "slow": played 12 % slower; "noisy":
    white noise at 20 dB SNR.)

    Parameters
    ----------
    samples : (N,) float array
    sample_rate : int

    Returns
    -------
    (F, 20) float32 array
        One row per 10 ms, ``F = ceil(N / hop)``.
    """
    return _cepstra(_log_mel(*_frames(samples, sample_rate), sample_rate))


def _cepstra(logmel: np.ndarray) -> np.ndarray:
    """:func:`spectra` of a log-mel spectrum."""
    bands = logmel.shape[1]
    dct = np.cos(np.pi / bands * (np.arange(bands)[None, :] + 0.5) * np.arange(1, _COEFFICIENTS + 1)[:, None])
    cepstra = logmel @ dct.T
    features = np.hstack([cepstra, 2.0 * np.gradient(cepstra, axis=0)]) if len(cepstra) > 1 else \
        np.hstack([cepstra, np.zeros_like(cepstra)])
    features -= features.mean(axis=0)
    features /= features.std(axis=0) + 1e-6
    return features.astype(np.float32)


def _frames(samples: np.ndarray, sample_rate: int) -> tuple[np.ndarray, int]:
    """Windowed frames every hop, centred on ``hop * i`` (zero padded), and the FFT size."""
    samples = np.asarray(samples, np.float64)
    hop = max(1, round(HOP_S * sample_rate))
    window = max(8, round(_WINDOW_S * sample_rate))
    count = max(1, math.ceil(len(samples) / hop))
    padded = np.zeros(count * hop + window, np.float64)
    start = window // 2
    padded[start:start + len(samples)] = samples
    index = np.arange(window)[None, :] + hop * np.arange(count)[:, None]
    return padded[index] * np.hanning(window)[None, :], 1 << (window - 1).bit_length()


def _log_mel(frames: np.ndarray, size: int, sample_rate: int) -> np.ndarray:
    power = np.abs(np.fft.rfft(frames, size, axis=1)) ** 2
    top = min(7600.0, sample_rate / 2.0)
    mel = np.linspace(_mel(80.0), _mel(top), _MEL_BANDS + 2)
    edges = 700.0 * (10 ** (mel / 2595.0) - 1.0) / (sample_rate / size)
    bins = np.arange(power.shape[1])
    bank = np.zeros((_MEL_BANDS, power.shape[1]))
    for b in range(_MEL_BANDS):
        left, centre, right = edges[b], edges[b + 1], edges[b + 2]
        rising = (bins - left) / max(centre - left, 1e-9)
        falling = (right - bins) / max(right - centre, 1e-9)
        bank[b] = np.clip(np.minimum(rising, falling), 0.0, None)
    return np.log(power @ bank.T + 1e-10)


def _mel(hz: float) -> float:
    return 2595.0 * math.log10(1.0 + hz / 700.0)


def levels_db(samples: np.ndarray, sample_rate: int) -> np.ndarray:
    """Each 10 ms frame's level in dB (RMS over the window)."""
    return _levels(_frames(samples, sample_rate)[0])


def _levels(frames: np.ndarray) -> np.ndarray:
    return 10.0 * np.log10(np.mean(frames ** 2, axis=1) + 1e-12)


# --------------------------------------------------------------------------- dynamic time warping


@njit(cache=True, nogil=True)
def _banded_dtw(a, b, lo, hi):
    """The cheapest monotone path from (0, 0) to (N-1, M-1) with row i's columns in [lo[i], hi[i]).

    Cost is one minus the cosine similarity of the rows (both unit length). Steps: (1, 0), (0, 1), (1, 1),
    the diagonal weighted twice, as in the symmetric form, so no direction is cheaper by itself.
    Returns the path as (K, 2) int64 and its mean similarity.
    """
    n, m = a.shape[0], b.shape[0]
    width = 0
    for i in range(n):
        width = max(width, hi[i] - lo[i])
    inf = np.inf
    total = np.full((n, width), inf)
    step = np.zeros((n, width), np.int8)
    for i in range(n):
        for jj in range(hi[i] - lo[i]):
            j = lo[i] + jj
            d = 0.0
            for k in range(a.shape[1]):
                d += a[i, k] * b[j, k]
            d = 1.0 - d
            if i == 0 and j == 0:
                total[i, jj] = d
                continue
            best, move = inf, 0
            if jj > 0 and total[i, jj - 1] + d < best:  # from (i, j - 1)
                best, move = total[i, jj - 1] + d, 1
            if i > 0:
                up = j - lo[i - 1]
                if 0 <= up < hi[i - 1] - lo[i - 1] and total[i - 1, up] + d < best:  # from (i - 1, j)
                    best, move = total[i - 1, up] + d, 2
                if 0 <= up - 1 < hi[i - 1] - lo[i - 1] and total[i - 1, up - 1] + 2.0 * d < best:
                    best, move = total[i - 1, up - 1] + 2.0 * d, 3
            total[i, jj] = best
            step[i, jj] = move
    path = np.zeros((n + m, 2), np.int64)
    i, j, k, similarity = n - 1, m - 1, 0, 0.0
    while True:
        path[k, 0], path[k, 1] = i, j
        k += 1
        d = 0.0
        for c in range(a.shape[1]):
            d += a[i, c] * b[j, c]
        similarity += d
        move = step[i, j - lo[i]]
        if move == 0:
            break
        if move == 1:
            j -= 1
        elif move == 2:
            i -= 1
        else:
            i -= 1
            j -= 1
    return path[:k][::-1].copy(), similarity / k


def _unit(features: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(features / (np.linalg.norm(features, axis=1, keepdims=True) + 1e-9),
                                dtype=np.float64)


def _pooled(features: np.ndarray, factor: int) -> np.ndarray:
    count = math.ceil(len(features) / factor)
    padded = np.concatenate([features, np.repeat(features[-1:], count * factor - len(features), axis=0)])
    return padded.reshape(count, factor, -1).mean(axis=1)


def _diagonal_band(n: int, m: int, radius: int) -> tuple[np.ndarray, np.ndarray]:
    centre = np.round(np.arange(n) * (m - 1) / max(n - 1, 1)).astype(np.int64)
    return np.clip(centre - radius, 0, m - 1), np.clip(centre + radius + 1, 1, m)


def _corridor(coarse_path: np.ndarray, n: int, m: int, factor: int, radius: int) -> tuple[np.ndarray, np.ndarray]:
    """Each fine row's columns within ``radius`` of the coarse path, scaled up by ``factor``."""
    lo = np.full(n, m, np.int64)
    hi = np.zeros(n, np.int64)
    for ci, cj in coarse_path:
        rows = slice(ci * factor, min(n, (ci + 1) * factor))
        lo[rows] = np.minimum(lo[rows], max(0, cj * factor - radius))
        hi[rows] = np.maximum(hi[rows], min(m, (cj + 1) * factor + radius))
    # Monotone and reaching both corners, so a path always exists.
    lo = np.minimum.accumulate(lo[::-1])[::-1]
    hi = np.maximum.accumulate(hi)
    lo[0], hi[-1] = 0, m
    return lo, np.maximum(hi, lo + 1)


def warp_path(reference: np.ndarray, recording: np.ndarray) -> tuple[np.ndarray, float]:
    """The warping path between two spectra sequences, coarse to fine: ``(K, 2)`` frame pairs and the mean
    cosine similarity along it."""
    a, b = _unit(reference), _unit(recording)
    n, m = len(a), len(b)
    if n * m <= 4_000_000:  # up to about 20 s each: one pass in a wide band
        radius = max(int(_BAND_LEAST_S / HOP_S), int(_BAND_SHARE * max(n, m)))
        lo, hi = _diagonal_band(n, m, radius)
        return _banded_dtw(a, b, lo, hi)
    ca, cb = _unit(_pooled(a, _COARSE)), _unit(_pooled(b, _COARSE))
    radius = max(int(_BAND_LEAST_S / HOP_S / _COARSE), int(_BAND_SHARE * max(len(ca), len(cb))))
    coarse, _ = _banded_dtw(ca, cb, *_diagonal_band(len(ca), len(cb), radius))
    return _banded_dtw(a, b, *_corridor(coarse, n, m, _COARSE, _CORRIDOR))


# --------------------------------------------------------------------------- spans


def _carry(path: np.ndarray, frame: float, last: bool) -> float:
    """The recording frame the path pairs with reference frame ``frame``: its first (a start) or last (an end)."""
    i = min(int(round(frame)), int(path[-1, 0]))
    rows = np.flatnonzero(path[:, 0] == i)
    return float(path[rows[-1] if last else rows[0], 1])


def _pauses(levels: np.ndarray) -> np.ndarray:
    """Which recording frames lie in a pause: quiet for at least :data:`_PAUSE_S`."""
    loud = np.percentile(levels, 95)
    quiet = levels < loud - _SILENT_BELOW_DB
    pause = np.zeros_like(quiet)
    shortest = int(round(_PAUSE_S / HOP_S))
    start = None
    for index, value in enumerate(np.append(quiet, False)):
        if value and start is None:
            start = index
        elif not value and start is not None:
            if index - start >= shortest:
                pause[start:index] = True
            start = None
    return pause


def _fit_to_sound(start: float, end: float, pause: np.ndarray) -> tuple[float, float]:
    """A syllable's frames moved out of the recording's pauses: its start after one, its end before one, and
    a pause inside it cut out with the shorter side (a speaker's pause the transcript does not have lands
    inside the syllable before it, as the path waits there)."""
    last = len(pause) - 1
    s, e = int(np.clip(round(start), 0, last)), int(np.clip(round(end), 0, last + 1))
    while s < e and pause[s]:
        s += 1
    while e > s and pause[e - 1]:
        e -= 1
    inside = np.flatnonzero(pause[s:e])
    if inside.size:
        first, after = s + int(inside[0]), s + int(inside[-1]) + 1
        s, e = (s, first) if first - s >= e - after else (after, e)
    return float(s), float(max(e, s + 1))


def align_spans(recording: np.ndarray, recording_rate: int, reading: np.ndarray, reading_rate: int,
                reading_spans_s: Sequence[tuple[float, float]], syllable: Sequence[bool]) -> Alignment:
    """Where each item of a reading lies in a recording of the same words.

    Parameters
    ----------
    recording : (N,) float array
        The recording, mono.
    recording_rate : int
    reading : (M,) float array
        Our own voice reading the same transcript.
    reading_rate : int
    reading_spans_s : sequence of (float, float)
        Each item's span in the reading, exact.
    syllable : sequence of bool
        Which items are syllables (the others are pauses, which take the gaps the syllables leave).

    Returns
    -------
    Alignment
        The items' spans in the recording and the match score.
    """
    frames, size = _frames(recording, recording_rate)  # once, for both its cepstra and its levels
    heard = _cepstra(_log_mel(frames, size, recording_rate))
    path, score = warp_path(spectra(reading, reading_rate), heard)
    pause = _pauses(_levels(frames))
    spans: list[tuple[float, float]] = []
    previous_end = 0.0
    for (start_s, end_s), is_syllable in zip(reading_spans_s, syllable, strict=True):
        if not is_syllable:
            spans.append((previous_end, previous_end))  # filled in below, once the next syllable is placed
            continue
        start = _carry(path, start_s / HOP_S, last=False)
        end = _carry(path, max(start_s, end_s - HOP_S) / HOP_S, last=True) + 1.0
        start, end = _fit_to_sound(start, end, pause)
        start = max(start, previous_end / HOP_S)
        end = max(end, start + 1.0)
        spans.append((start * HOP_S, end * HOP_S))
        previous_end = end * HOP_S
    duration = len(recording) / recording_rate
    spans = [(min(s, duration), min(e, duration)) for s, e in spans]
    return Alignment(tuple(_pauses_between(spans, syllable, duration)), _match(path, pause), float(score))


def _match(path: np.ndarray, pause: np.ndarray) -> float:
    """The share of windows of the reading over which the path's tempo stays within :data:`_TEMPO_LIMIT`.

    A wrong transcript sends the path along long runs where one sound stands still while the other goes
    on; the speaker's own pauses do that too, so their frames are not counted.
    """
    speaking = ~pause[np.clip(path[:, 1], 0, len(pause) - 1)]
    steady = []
    last = int(path[-1, 0])
    for start in range(0, max(1, last - _TEMPO_WINDOW + 1), _TEMPO_WINDOW // 10):
        inside = (path[:, 0] >= start) & (path[:, 0] < start + _TEMPO_WINDOW)
        heard = len(np.unique(path[inside & speaking, 1]))
        tempo = heard / _TEMPO_WINDOW
        steady.append(1.0 / _TEMPO_LIMIT <= tempo <= _TEMPO_LIMIT)
    return float(np.mean(steady)) if steady else 1.0


def _pauses_between(spans: list[tuple[float, float]], syllable: Sequence[bool], duration_s: float
                    ) -> list[tuple[float, float]]:
    """Each pause item spans the gap from the syllable before it to the syllable after it."""
    out = list(spans)
    for index, is_syllable in enumerate(syllable):
        if is_syllable:
            continue
        before = next((out[k][1] for k in range(index - 1, -1, -1) if syllable[k]), 0.0)
        after = next((out[k][0] for k in range(index + 1, len(out)) if syllable[k]), duration_s)
        out[index] = (before, max(before, after))
    return out
