"""Measuring a voice from outside: median pitch by autocorrelation, and loudness in and out of syllables.

Shared by the tests, ``benchmarks/bench_voices.py`` and ``tools/kokoro_gains.py``; numpy only.
"""

from __future__ import annotations

import numpy as np

_FMIN, _FMAX = 60.0, 500.0


def _frame_pitch(frame: np.ndarray, sr: int) -> float:
    """Pitch of one frame in Hz, or 0.0 if it is not clearly periodic."""
    frame = frame - frame.mean()
    spectrum = np.fft.rfft(frame, 2 * len(frame))
    corr = np.fft.irfft(spectrum * np.conj(spectrum))[: len(frame)]
    if corr[0] <= 0:
        return 0.0
    corr = corr / corr[0]
    lo, hi = int(sr / _FMAX), int(sr / _FMIN)
    window = corr[lo:hi]
    if len(window) == 0:
        return 0.0
    best = float(window.max())
    if best < 0.5:
        return 0.0
    # The first peak that is nearly as high as the best: the period, not a multiple of it.
    lag = lo + int(np.argmax(window >= 0.9 * best))
    while lag + 1 < hi and corr[lag + 1] > corr[lag]:
        lag += 1
    return sr / lag


def median_pitch_hz(audio: np.ndarray, sr: int, frame_s: float = 0.04, hop_s: float = 0.01) -> float:
    """Median pitch over the voiced frames (those within 25 dB of the loudest and clearly periodic); 0 if none."""
    audio = np.asarray(audio, np.float64)
    n, hop = int(frame_s * sr), int(hop_s * sr)
    frames = [audio[i : i + n] for i in range(0, len(audio) - n, hop)]
    if not frames:
        return 0.0
    power = np.array([np.mean(f**2) for f in frames])
    loud = power > power.max() * 10 ** (-25 / 10)
    pitches = [p for f, ok in zip(frames, loud, strict=True) if ok and (p := _frame_pitch(f, sr)) > 0]
    return float(np.median(pitches)) if pitches else 0.0


def rms_db(audio: np.ndarray) -> float:
    """Root-mean-square level in dB re full scale (-inf for silence)."""
    audio = np.asarray(audio, np.float64)
    value = float(np.sqrt(np.mean(audio**2))) if len(audio) else 0.0
    return 20 * np.log10(value) if value > 0 else float("-inf")
