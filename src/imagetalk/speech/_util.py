"""Helpers the voices share: checking input, clauses, joining speech, fades, WAV files."""

from __future__ import annotations

import math
import os
import sys
import tempfile
import wave
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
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


def word_pieces(n: int, word_of: list[int], limit: int) -> list[tuple[int, int]]:
    """Cut ``n`` syllables into balanced pieces of at most ``limit``, at word boundaries where possible."""
    if n <= limit:
        return [(0, n)]
    count = -(-n // limit)
    cuts, start = [], 0
    for k in range(1, count):
        ideal = round(k * n / count)
        # nearest word boundary to the ideal cut, keeping the piece within the limit
        best = ideal
        for d in range(0, 8):
            for c in (ideal - d, ideal + d):
                if start < c < n and c - start <= limit and word_of[c] != word_of[c - 1]:
                    best = c
                    break
            else:
                continue
            break
        best = min(max(best, start + 1), start + limit)
        cuts.append((start, best))
        start = best
    cuts.append((start, n))
    out: list[tuple[int, int]] = []
    for a, b in cuts:  # the last piece may still be too long if the cuts drifted: split it plainly
        while b - a > limit:
            out.append((a, a + limit))
            a += limit
        out.append((a, b))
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


@dataclass(frozen=True)
class Joined:
    """What :func:`join_into` keeps of consecutive pieces of speech: everything but the samples.

    Attributes
    ----------
    sample_rate : int
        Samples per second.
    items : tuple of Item
        The syllables and pauses of all pieces, in order.
    spans_s : tuple of (float, float)
        ``(start_s, end_s)`` of each item, from the start of the first piece.
    n_samples : int
        Length of the joined audio.
    voice : str
        Name of the voice that spoke (that of the first piece).
    """

    sample_rate: int
    items: tuple[Item, ...]
    spans_s: tuple[tuple[float, float], ...]
    n_samples: int
    voice: str


def join_into(pieces: Iterable[Speech], write: Callable[[np.ndarray], object], whole_samples: bool = False
              ) -> Joined:
    """Join consecutive pieces (e.g. from ``speak_clauses``), handing each one's samples to ``write`` as it comes.

    Only the timing is kept, so with ``write`` appending to a file the memory
    does not grow with the length of the speech.

    Parameters
    ----------
    pieces : iterable of Speech
        Played back to back; spans of each start at its own 0.
    write : callable
        Called with each piece's float32 samples, in order.
    whole_samples : bool
        How a span is moved to its place. False: its seconds plus the
        piece's offset in seconds, as :func:`join_speech` does (so this equals
        it exactly). True: its start and end in whole samples plus the offset,
        divided by the rate once, as a voice that fills one buffer for a whole
        text counts (so joining its clauses gives exactly its whole-text spans);
        the pieces' spans must then lie on samples.

    Raises
    ------
    ValueError
        If there are no pieces or their sample rates differ.
    """
    rate: int | None = None
    voice = ""
    items: list[Item] = []
    spans: list[tuple[float, float]] = []
    offset = 0
    for piece in pieces:
        if rate is None:
            rate, voice = piece.sample_rate, piece.voice
        elif piece.sample_rate != rate:
            raise ValueError("join_speech: pieces have different sample rates")
        items.extend(piece.items)
        if whole_samples:
            spans.extend(((offset + round(a * rate)) / rate, (offset + round(b * rate)) / rate)
                         for a, b in piece.spans_s)
        else:
            shift = offset / rate
            spans.extend((a + shift, b + shift) for a, b in piece.spans_s)
        audio = piece.audio.astype(np.float32, copy=False)
        write(audio)
        offset += len(audio)
    if rate is None:
        raise ValueError("join_speech needs at least one piece")
    return Joined(rate, tuple(items), tuple(spans), offset, voice)


def clause_pieces(speak: Callable[[tuple[Item, ...], float], Speech], items: tuple[Item, ...], rate: float,
                  sample_rate: int, name: str) -> Iterator[Speech]:
    """``speak`` each clause (see :func:`clauses`) of checked ``items`` in turn; leading pauses as silence.

    For a voice whose clauses do not touch each other (a pause always
    separates them), the pieces are its whole-text audio cut at the clauses.
    """
    for a, b in clauses(items):
        if any(isinstance(it, Syllable) for it in items[a:b]):
            yield speak(items[a:b], rate)
        else:  # leading pauses: voices refuse a text with nothing to say
            yield silence_speech(items[a:b], sample_rate, rate, name)


def join_speech(pieces: Iterable[Speech]) -> Speech:
    """One Speech from consecutive pieces (e.g. from ``speak_clauses``), spans shifted to match.

    Raises
    ------
    ValueError
        If there are no pieces or their sample rates differ.
    """
    chunks: list[np.ndarray] = []
    joined = join_into(pieces, chunks.append)
    return Speech(np.concatenate(chunks), joined.sample_rate, joined.items, joined.spans_s, joined.voice)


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


#: One loudness for every voice: each voice's output is scaled by a fixed gain that brings its everyday speech
#: to -16 LUFS (ITU-R BS.1770, measured once with pyloudnorm: ``tools/kokoro_gains.py``), and the rare peaks
#: above the knee are bent under the ceiling, so nothing clips.
TARGET_LUFS = -16.0
_KNEE = 0.8  # samples louder than this are bent smoothly towards ...
_CEILING = 0.98  # ... this, which none reaches


def soft_limit(audio: np.ndarray) -> np.ndarray:
    """Samples above the knee bent smoothly (tanh) under the ceiling; those below it unchanged.

    Why not scale a clause down to its peak: that makes clauses with one loud
    plosive quieter than their neighbours, and a fixed gain then no longer
    gives one loudness. Only the rare peaks above 0.8 are touched.
    """
    magnitude = np.abs(audio)
    over = magnitude > _KNEE
    if not over.any():
        return audio
    room = _CEILING - _KNEE
    bent = _KNEE + room * np.tanh((magnitude[over] - _KNEE) / room)
    out = audio.copy()
    out[over] = np.sign(audio[over]) * bent
    return out


def at_loudness(audio: np.ndarray, gain_db: float) -> np.ndarray:
    """``audio`` scaled by ``gain_db`` and soft-limited (:func:`soft_limit`): a voice's output at one loudness.

    Pointwise, so a clause made in parts is the same as made whole."""
    return soft_limit(np.asarray(audio, np.float32) * np.float32(10 ** (gain_db / 20)))


def fetched_into_cache(target: Path, lock, announce: str | None, fetch: Callable[[Path], Path]) -> Path:
    """``target``, fetched once into the cache: ``fetch(folder)`` makes the file in a temporary folder beside
    it, which is then moved into place, so a half-fetched file is never taken for a whole one.

    ``lock`` keeps two threads from fetching at once; ``announce`` is printed on standard error first (None:
    quiet). Raises VoiceError if the cache folder cannot be made (``fetch`` raises its own).
    """
    with lock:
        if target.is_file():
            return target
        try:
            target.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise VoiceError(f"cannot create the cache folder {str(target.parent)!r} ({exc}); "
                             "set IMAGETALK_CACHE to a writable folder") from None
        if announce:
            print(announce, file=sys.stderr, flush=True)
        with tempfile.TemporaryDirectory(prefix=".download-", dir=target.parent) as folder:
            os.replace(fetch(Path(folder)), target)
    return target
