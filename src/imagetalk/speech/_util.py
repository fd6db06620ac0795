"""Helpers the voices share: checking input, clauses, joining speech, fades, WAV files."""

from __future__ import annotations

import math
import os
import tempfile
import wave
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path

import numpy as np

from imagetalk.errors import OutputError, SettingsError, TextInputError, VoiceError
from imagetalk.types import Item, Pause, Speech, Syllable

RATE_MIN, RATE_MAX = 0.5, 2.0


def check_rate(rate: float) -> float:
    """``rate`` as a float, or SettingsError if it is not within 0.5..2.0."""
    if isinstance(rate, bool) or not isinstance(rate, (int, float)) or not math.isfinite(rate) \
            or not RATE_MIN <= rate <= RATE_MAX:
        raise SettingsError(f"speaking rate {rate!r} is out of range; use a value from 0.5 to 2.0")
    return float(rate)


def check_items(items: Iterable[Item]) -> tuple[Item, ...]:
    """The items as a tuple, after checking they are syllables and sane pauses with something to say."""
    items = tuple(items)
    for it in items:
        if not isinstance(it, (Syllable, Pause)):
            raise TypeError(f"speak() takes Syllable and Pause items, not {type(it).__name__}")
        if isinstance(it, Pause) and not (math.isfinite(it.seconds) and it.seconds >= 0):
            raise ValueError(f"pause {it.text!r} has invalid length {it.seconds!r} s")
    if not any(isinstance(it, Syllable) for it in items):
        raise TextInputError("there is nothing to say: the text has no syllables; give some Chinese text")
    return items


def clauses(items: Sequence[Item]) -> Iterator[tuple[int, int]]:
    """(start, end) index ranges: each run of syllables with the pauses that follow it.

    Leading pauses form their own range. Splitting here keeps each piece's
    intonation whole (a pause is where a speaker breathes anyway).
    """
    i, n = 0, len(items)
    while i < n:
        j = i
        while j < n and isinstance(items[j], Syllable):
            j += 1
        while j < n and isinstance(items[j], Pause):
            j += 1
        yield i, j
        i = j


def words(syllables: Sequence[Syllable]) -> list[int]:
    """Word number of each syllable, from :attr:`Syllable.word`.

    A word of N characters takes the next N syllables that carry it, so a word
    said twice in a row ("谢谢谢谢") still counts as two words.
    """
    out: list[int] = []
    number, left, current = -1, 0, None
    for syl in syllables:
        if left > 0 and syl.word and syl.word == current:
            left -= 1
        else:
            number += 1
            current = syl.word
            left = max(len(syl.word), 1) - 1 if syl.word else 0
        out.append(number)
    return out


def fade(audio: np.ndarray, sample_rate: int, seconds: float = 0.003, *, start: bool = True,
         end: bool = True) -> np.ndarray:
    """Short linear fade in and out, so a cut between samples does not click (in place; returned).

    ``start`` / ``end`` False leave that end as it is (an end that continues seamlessly into other audio).
    """
    n = min(len(audio) // 2, int(seconds * sample_rate))
    if n > 0:
        ramp = np.linspace(0.0, 1.0, n, endpoint=False, dtype=np.float32)
        if start:
            audio[:n] *= ramp
        if end:
            audio[-n:] *= ramp[::-1]
    return audio


def silence_speech(items: tuple[Item, ...], sample_rate: int, rate: float, voice: str) -> Speech:
    """Speech for a run of pauses only."""
    spans, cursor = [], 0
    for it in items:
        assert isinstance(it, Pause)
        n = int(round(it.seconds / rate * sample_rate))
        spans.append((cursor / sample_rate, (cursor + n) / sample_rate))
        cursor += n
    return Speech(np.zeros(cursor, np.float32), sample_rate, items, tuple(spans), voice)


def join_speech(pieces: Iterable[Speech]) -> Speech:
    """One Speech from consecutive pieces (e.g. from ``speak_clauses``), spans shifted to match.

    Raises
    ------
    ValueError
        If there are no pieces or their sample rates differ.
    """
    pieces = list(pieces)
    if not pieces:
        raise ValueError("join_speech needs at least one piece")
    rate = pieces[0].sample_rate
    if any(p.sample_rate != rate for p in pieces):
        raise ValueError("join_speech: pieces have different sample rates")
    items: list[Item] = []
    spans: list[tuple[float, float]] = []
    offset = 0
    for p in pieces:
        shift = offset / rate
        items.extend(p.items)
        spans.extend((a + shift, b + shift) for a, b in p.spans_s)
        offset += len(p.audio)
    audio = np.concatenate([p.audio.astype(np.float32, copy=False) for p in pieces])
    return Speech(audio, rate, tuple(items), tuple(spans), pieces[0].voice)


# ----------------------------------------------------------------------------- WAV files


def read_wav(path: Path) -> tuple[np.ndarray, int]:
    """Mono float32 samples and sample rate of a PCM WAV file.

    Raises
    ------
    VoiceError
        Naming the file, if it is not a readable 8/16/24/32-bit PCM WAV.
    """
    try:
        with wave.open(str(path), "rb") as w:
            channels, width, rate, n = w.getnchannels(), w.getsampwidth(), w.getframerate(), w.getnframes()
            raw = w.readframes(n)
    except (wave.Error, EOFError, OSError, ValueError) as exc:
        raise VoiceError(f"pool file {str(path)!r} is not a readable WAV ({exc}); re-record it or delete it") from None
    if rate <= 0 or channels <= 0 or width not in (1, 2, 3, 4) or len(raw) < width * channels:
        raise VoiceError(f"pool file {str(path)!r} is empty or not PCM audio; re-record it or delete it")
    raw = raw[: len(raw) - len(raw) % (width * channels)]
    if width == 1:
        data = (np.frombuffer(raw, np.uint8).astype(np.float32) - 128.0) / 128.0
    elif width == 2:
        data = np.frombuffer(raw, "<i2").astype(np.float32) / 32768.0
    elif width == 3:
        b = np.frombuffer(raw, np.uint8).reshape(-1, 3).astype(np.int32)
        v = b[:, 0] | (b[:, 1] << 8) | (b[:, 2] << 16)
        data = (np.where(v >= 1 << 23, v - (1 << 24), v)).astype(np.float32) / float(1 << 23)
    else:
        data = np.frombuffer(raw, "<i4").astype(np.float32) / float(1 << 31)
    return data.reshape(-1, channels).mean(axis=1).astype(np.float32), rate


def write_wav(path: Path, audio: np.ndarray, sample_rate: int) -> None:
    """Write 16-bit mono PCM atomically (a half-written file would be a corrupt pool entry)."""
    pcm = (np.clip(audio, -1.0, 1.0) * 32767.0).round().astype("<i2")
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=".tmp-", suffix=".wav", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh, wave.open(fh, "wb") as w:
            w.setnchannels(1)
            w.setsampwidth(2)
            w.setframerate(int(sample_rate))
            w.writeframes(pcm.tobytes())
        os.replace(tmp, path)
    except OSError as exc:
        Path(tmp).unlink(missing_ok=True)
        raise OutputError(f"cannot write {str(path)!r} ({exc}); check the folder is writable") from None


def resample(audio: np.ndarray, src_rate: int, dst_rate: int) -> np.ndarray:
    """Linear-interpolation resampling: enough for joining short syllables from another voice."""
    if src_rate == dst_rate or len(audio) == 0:
        return audio.astype(np.float32, copy=False)
    n = max(1, int(round(len(audio) * dst_rate / src_rate)))
    x = np.arange(n, dtype=np.float64) * (src_rate / dst_rate)
    return np.interp(x, np.arange(len(audio)), audio).astype(np.float32)
