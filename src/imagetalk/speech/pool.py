"""The paper's phoneme pool (§4, §5.1): speech joined from recorded syllables.

A pool is a folder of WAV files, one per syllable, named by toned pinyin with
``ü`` written ``v``: ``ma1.wav``, ``lv4.wav``; a toneless ``ma.wav`` stands in
for any tone of ``ma`` that has no file of its own. Files may be 8/16/24/32-bit
PCM, mono or stereo, at any sample rate (the pool speaks at the rate of its
``pool.json`` manifest, or of its first file, and resamples the others).

Every syllable is trimmed of silence and fitted into a 300-400 ms slot (the
paper speaks 3-4 syllables a second): a shorter one is padded with silence, a
longer one is time-compressed by plain overlap-add. Slots are joined with a
15 ms crossfade so no click marks the seam. This is deliberately the simple
method of the paper, not a prosody model: it sounds like read-out syllables.

Syllables the pool lacks are spoken by a fallback voice (espeak), with one
warning naming them, so a partial pool still says everything.
"""

from __future__ import annotations

import json
import logging
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from imagetalk.errors import TextInputError, VoiceError
from imagetalk.speech._util import (
    Joined,
    check_items,
    check_rate,
    clause_pieces,
    join_into,
    read_wav,
    resample,
    write_wav,
)
from imagetalk.speech.pinyin import baker_phones, parse_spoken, toned_syllables
from imagetalk.types import Item, Pause, Speech, Syllable

__all__ = ["PoolVoice", "PoolReport", "build_pool", "check_pool", "fit_syllable", "POOL_NOTE"]

_log = logging.getLogger(__name__)

POOL_NOTE = "a folder of recorded syllables (ma1.wav ...); make one with 'imagetalk pool build DIR'"
MANIFEST = "pool.json"
SLOT_MIN_S = 0.30  # the paper: 3-4 syllables a second
SLOT_MAX_S = 0.40
CROSSFADE_S = 0.015
_TRIM_DB = -40.0  # below the file's loudest 5 ms frame counts as silence
_FRAME_S = 0.005
_GUARD_S = 0.005  # kept before the first loud frame so a plosive burst is not cut
_OLA_WINDOW_S = 0.030
_MAX_NAMED = 12  # missing syllables named in a warning


def _trim(audio: np.ndarray, sample_rate: int) -> np.ndarray:
    """The part of a recording between its first and last frame above the silence threshold."""
    frame = max(1, int(_FRAME_S * sample_rate))
    n = len(audio) // frame
    if n == 0:
        return audio
    energy = (audio[: n * frame].astype(np.float64).reshape(n, frame) ** 2).mean(axis=1)
    peak = float(energy.max())
    if peak <= 0.0:
        return audio[:0]
    loud = np.nonzero(energy > peak * 10 ** (_TRIM_DB / 10))[0]
    guard = int(_GUARD_S * sample_rate)
    return audio[max(0, loud[0] * frame - guard) : min(len(audio), (loud[-1] + 1) * frame + guard)]


def _compress(audio: np.ndarray, target: int, sample_rate: int) -> np.ndarray:
    """Shorten to ``target`` samples by overlap-add of Hann windows read at a faster hop.

    Plain OLA (no waveform-similarity search): the pitch stays, with some
    roughness at strong compression, which the paper's simple method accepts.
    """
    win = max(16, int(_OLA_WINDOW_S * sample_rate)) // 2 * 2
    if len(audio) <= win or target <= win:
        return audio[:target].copy()
    hop_out = win // 2
    frames = (target - win) // hop_out + 1
    hop_in = (len(audio) - win) / max(frames - 1, 1)
    window = np.hanning(win).astype(np.float64)
    out = np.zeros(target, np.float64)
    norm = np.zeros(target, np.float64)
    for k in range(frames):
        a = int(round(k * hop_in))
        b = k * hop_out
        out[b : b + win] += audio[a : a + win] * window
        norm[b : b + win] += window
    tail = (frames - 1) * hop_out + win
    if tail < target:  # the last few samples: copy the recording's own end
        out[tail:] = audio[len(audio) - (target - tail) :]
        norm[tail:] = 1.0
    return (out / np.maximum(norm, 1e-3)).astype(np.float32)


def fit_syllable(audio: np.ndarray, sample_rate: int, rate: float = 1.0) -> np.ndarray:
    """Trim a recorded syllable and fit it into a slot of 300-400 ms (divided by ``rate``).

    Parameters
    ----------
    audio : (N,) float array
        The recording.
    sample_rate : int
        Its samples per second.
    rate : float
        Speaking rate; 2.0 makes 150-200 ms slots.

    Returns
    -------
    (M,) float32 array
        Padded with silence at the end up to the minimum slot, or compressed to the maximum.
    """
    lo = int(round(SLOT_MIN_S / rate * sample_rate))
    hi = int(round(SLOT_MAX_S / rate * sample_rate))
    voiced = _trim(np.asarray(audio, np.float32), sample_rate)
    if len(voiced) > hi:
        voiced = _compress(voiced, hi, sample_rate)
    edge = min(len(voiced) // 2, int(0.003 * sample_rate))
    voiced = voiced.astype(np.float32, copy=True)
    if edge:  # the trim cut mid-waveform: a tiny fade keeps it from clicking
        ramp = np.linspace(0.0, 1.0, edge, endpoint=False, dtype=np.float32)
        voiced[:edge] *= ramp
        voiced[-edge:] *= ramp[::-1]
    if len(voiced) < lo:
        voiced = np.concatenate([voiced, np.zeros(lo - len(voiced), np.float32)])
    return voiced


def _key(spoken: str) -> tuple[str, str] | None:
    """(toned, toneless) file stems for a spoken reading: ``"lü4"`` -> ``("lv4", "lv")``."""
    parsed = parse_spoken(spoken)
    if parsed is None:
        return None
    return parsed[0] + parsed[1], parsed[0]


@dataclass(frozen=True)
class PoolReport:
    """What a pool folder holds (``imagetalk pool check``).

    Attributes
    ----------
    folder : Path
    sample_rate : int
        Of the manifest or the first readable file; 0 if none.
    present : tuple of str
        Syllables with a file (toned or toneless).
    missing : tuple of str
        Toned syllables of the inventory with no file.
    corrupt : tuple of (str, str)
        File name and what is wrong with it.
    extra : tuple of str
        WAV files whose names are not syllables (ignored).
    licence : str
        From the manifest, else that of the recordings.
    """

    folder: Path
    sample_rate: int
    present: tuple[str, ...]
    missing: tuple[str, ...]
    corrupt: tuple[tuple[str, str], ...] = ()
    extra: tuple[str, ...] = ()
    licence: str = "that of the recordings"
    voice: str = field(default="", compare=False)

    @property
    def usable(self) -> bool:
        """Whether the folder can speak at all (it has at least one good file)."""
        return bool(self.present)

    @property
    def complete(self) -> bool:
        """Every syllable present and no file corrupt."""
        return not self.missing and not self.corrupt

    def summary(self) -> str:
        """One line: counts, and the first few missing or corrupt names."""
        total = len(self.present) + len(self.missing)
        text = f"{len(self.present)} of {total} syllables"
        if self.missing:
            more = " ..." if len(self.missing) > _MAX_NAMED else ""
            text += f"; missing {', '.join(self.missing[:_MAX_NAMED])}{more}"
        if self.corrupt:
            text += f"; corrupt: {', '.join(name for name, _ in self.corrupt)}"
        return text


def _scan(folder: Path) -> dict[str, Path]:
    """WAV files of a folder by stem (lower case, ``ü`` as ``v``)."""
    return {p.stem.lower().replace("ü", "v"): p for p in sorted(folder.glob("*.wav")) if p.is_file()}


def _manifest(folder: Path) -> dict:
    try:
        data = json.loads((folder / MANIFEST).read_text(encoding="utf-8"))
        return data if isinstance(data, dict) else {}
    except (OSError, ValueError):
        return {}


def check_pool(folder: str | Path, syllables: Iterable[str] | None = None) -> PoolReport:
    """Which syllables a pool folder has, lacks, and which of its files are broken.

    Parameters
    ----------
    folder : path
    syllables : iterable of str, optional
        The toned syllables it should cover; by default every one the text
        front end can produce (:func:`~imagetalk.speech.pinyin.toned_syllables`).
        A toneless file (``ma.wav``) covers every tone of its syllable.
    """
    folder = Path(folder)
    wanted = tuple(syllables) if syllables is not None else toned_syllables()
    if not folder.is_dir():
        return PoolReport(folder, 0, (), tuple(wanted))
    files = _scan(folder)
    corrupt, rate = [], 0
    good: set[str] = set()
    for stem, path in files.items():
        try:
            _, file_rate = read_wav(path)
        except VoiceError as exc:
            corrupt.append((path.name, str(exc)))
            continue
        good.add(stem)
        rate = rate or file_rate
    present, missing = [], []
    for syl in wanted:
        key = _key(syl)
        if key and (key[0] in good or key[1] in good):
            present.append(syl)
        else:
            missing.append(syl)
    extra = tuple(files[s].name for s in sorted(good) if baker_phones(s if s[-1:].isdigit() else s + "1") is None)
    meta = _manifest(folder)
    return PoolReport(folder, int(meta.get("sample_rate", rate) or rate), tuple(present), tuple(missing),
                      tuple(corrupt), extra, str(meta.get("licence", "that of the recordings")),
                      str(meta.get("voice", "")))


class PoolVoice:
    """Speech joined from a folder of recorded syllables (the paper's phoneme pool).

    Parameters
    ----------
    folder : path
        The pool folder.
    fallback : Voice, optional
        Speaks syllables the pool lacks; espeak by default (made when first needed).

    Raises
    ------
    VoiceError
        If the folder does not exist or has no WAV files.
    """

    licence = "that of the recordings"

    def __init__(self, folder: str | Path, fallback: object | None = None) -> None:
        self.folder = Path(folder)
        if not self.folder.is_dir():
            raise VoiceError(f"pool folder {str(self.folder)!r} does not exist; make one with "
                             f"'imagetalk pool build {self.folder}'")
        self._files = _scan(self.folder)
        if not self._files:
            raise VoiceError(f"pool folder {str(self.folder)!r} has no .wav files; make one with "
                             f"'imagetalk pool build {self.folder}'")
        meta = _manifest(self.folder)
        self.name = f"pool:{self.folder}"
        self.licence = str(meta.get("licence", PoolVoice.licence))
        rate = meta.get("sample_rate")
        if not isinstance(rate, int) or rate <= 0:
            rate = read_wav(next(iter(self._files.values())))[1]
        self.sample_rate: int = int(rate)
        self._fallback = fallback
        self._cache: dict[str, np.ndarray] = {}

    def _recording(self, spoken: str) -> np.ndarray | None:
        """The recording for a reading at the pool's sample rate, or None if the pool lacks it."""
        key = _key(spoken)
        if key is None:
            raise TextInputError(f"syllable reading {spoken!r} is not pinyin with a tone digit 1-5, like 'lv4'")
        stem = key[0] if key[0] in self._files else key[1] if key[1] in self._files else None
        if stem is None:
            return None
        if stem not in self._cache:
            audio, rate = read_wav(self._files[stem])  # VoiceError names the file
            self._cache[stem] = resample(audio, rate, self.sample_rate)
        return self._cache[stem]

    def _fallback_voice(self):  # noqa: ANN202 - any Voice
        if self._fallback is None:
            from imagetalk.speech.espeak import EspeakVoice

            self._fallback = EspeakVoice()
        return self._fallback

    def _from_fallback(self, syllable: Syllable) -> np.ndarray:
        voice = self._fallback_voice()
        speech = voice.speak([syllable], 1.0)
        a, b = speech.spans_s[0]
        rate = speech.sample_rate
        return resample(speech.audio[int(a * rate) : int(round(b * rate))], rate, self.sample_rate)

    def speak(self, items: Sequence[Item], rate: float = 1.0) -> Speech:
        """Join the pool's syllables and silences.

        Parameters
        ----------
        items : sequence of Syllable or Pause
        rate : float, optional
            0.5 to 2.0; slots are 300-400 ms divided by ``rate``, pauses ``seconds / rate``.

        Returns
        -------
        Speech
            Each syllable spans its slot; neighbours meet in the middle of their crossfade.

        Raises
        ------
        VoiceError
            If a pool file is corrupt (named), or the fallback voice fails.
        """
        rate = check_rate(rate)
        items = check_items(items)
        self._warn_missing(items)
        return self._join(items, rate)

    def speak_into(self, items: Sequence[Item], rate: float, write: Callable[[np.ndarray], object]) -> Joined:
        """Like :meth:`speak`, with the samples handed to ``write`` clause by clause instead of kept.

        Slots are crossfaded only within a clause (a pause separates clauses)
        and spans are counted in samples, so the samples written and the timing
        are exactly those of :meth:`speak`; the syllables the pool lacks are
        named in one warning for the whole text, before anything is written.
        """
        rate = check_rate(rate)
        items = check_items(items)
        self._warn_missing(items)
        return join_into(clause_pieces(self._join, items, rate, self.sample_rate, self.name), write,
                         whole_samples=True)

    def _warn_missing(self, items: tuple[Item, ...]) -> None:
        """One warning naming the syllables the pool lacks (the fallback voice speaks them)."""
        missing = {it.spoken for it in items if isinstance(it, Syllable) and self._recording(it.spoken) is None}
        if missing:
            names = sorted(missing)
            _log.warning("pool %s lacks %d syllable(s): %s; spoken by %s instead", self.folder, len(names),
                         ", ".join(names[:_MAX_NAMED]) + (" ..." if len(names) > _MAX_NAMED else ""),
                         getattr(self._fallback_voice(), "name", "the fallback voice"))

    def _join(self, items: tuple[Item, ...], rate: float) -> Speech:
        """The slots of ``items`` (checked), crossfaded, and their pauses."""
        sr = self.sample_rate
        clips: list[np.ndarray | None] = []
        for it in items:
            if isinstance(it, Pause):
                clips.append(None)
                continue
            recording = self._recording(it.spoken)
            if recording is None:
                recording = self._from_fallback(it)
            clips.append(fit_syllable(recording, sr, rate))
        xf = int(CROSSFADE_S * sr)
        total = sum(len(c) if c is not None else int(round(it.seconds / rate * sr))  # type: ignore[union-attr]
                    for c, it in zip(clips, items, strict=True))
        audio = np.zeros(total + xf, np.float32)
        bounds: list[list[int]] = []
        cursor = 0
        prev_syllable = False
        for clip, it in zip(clips, items, strict=True):
            if clip is None:
                n = int(round(it.seconds / rate * sr))  # type: ignore[union-attr]
                bounds.append([cursor, cursor + n])
                cursor += n
                prev_syllable = False
                continue
            start = cursor
            if prev_syllable and len(clip) > 2 * xf:  # overlap the previous slot's end
                start = cursor - xf
                ramp = np.linspace(0.0, 1.0, xf, endpoint=False, dtype=np.float32)
                piece = clip.copy()
                piece[:xf] *= ramp
                audio[start : start + xf] *= ramp[::-1]
                audio[start : start + len(piece)] += piece
                bounds[-1][1] = start + xf // 2
                bounds.append([start + xf // 2, start + len(clip)])
            else:
                audio[start : start + len(clip)] += clip
                bounds.append([start, start + len(clip)])
            cursor = start + len(clip)
            prev_syllable = True
        audio = np.clip(audio[:cursor], -1.0, 1.0)
        spans = tuple((a / sr, b / sr) for a, b in bounds)
        return Speech(audio, sr, items, spans, self.name)


def build_pool(folder: str | Path, voice: object, syllables: Iterable[str] | None = None,
               progress: Callable[[int, int, str], None] | None = None, overwrite: bool = False) -> PoolReport:
    """Fill a pool folder by having another voice say every syllable alone.

    Parameters
    ----------
    folder : path
        Created if needed.
    voice : Voice
        Who speaks, e.g. ``get_voice("neural")``. The caller chooses it by name
        (:func:`~imagetalk.speech.get_voice`): the pool is one of the voices the
        registry makes, so it does not look voices up itself.
    syllables : iterable of str, optional
        Toned readings to make (``"ma1"``); by default every one the text front
        end can produce (about 1,900: ~420 syllables times their tones).
    progress : callable, optional
        Called as ``progress(done, total, syllable)`` after each file, for a progress bar.
    overwrite : bool
        Make files that already exist again.

    Returns
    -------
    PoolReport
        :func:`check_pool` of the finished folder.

    Raises
    ------
    TextInputError
        If a requested syllable is not toned pinyin.
    OutputError
        If a file cannot be written.
    """
    folder = Path(folder)
    wanted = tuple(syllables) if syllables is not None else toned_syllables()
    for syl in wanted:
        if baker_phones(syl) is None:
            raise TextInputError(f"{syl!r} is not a Mandarin syllable with a tone digit 1-5, like 'ma1'")
    folder.mkdir(parents=True, exist_ok=True)
    for done, syl in enumerate(wanted, 1):
        key = _key(syl)
        assert key is not None
        target = folder / f"{key[0]}.wav"
        if overwrite or not target.is_file():
            item = Syllable(text=syl, pinyin=syl, spoken=syl, initial="", final="", zhuyin="", word=syl)
            speech = voice.speak([item], 1.0)  # type: ignore[attr-defined]
            a, b = speech.spans_s[0]
            rate = speech.sample_rate
            write_wav(target, speech.audio[int(a * rate) : int(round(b * rate))], rate)
        if progress is not None:
            progress(done, len(wanted), syl)
    meta = {"voice": getattr(voice, "name", ""), "sample_rate": int(getattr(voice, "sample_rate", 0)),
            "licence": getattr(voice, "licence", ""), "syllables": len(wanted)}
    (folder / MANIFEST).write_text(json.dumps(meta, ensure_ascii=False, indent=1) + "\n", encoding="utf-8")
    return check_pool(folder, wanted)
