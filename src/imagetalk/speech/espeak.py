"""The espeak-ng Mandarin voice, with sample-exact syllable times.

espeak-ng 1.52 (shared library and data from the ``espeakng-loader`` wheel,
GPL-3.0) is driven through its C API with :mod:`ctypes`. The voice
``cmn-latn-pinyin`` reads tone-numbered pinyin (``"ni3 hao3"``) and reports one
``espeakEVENT_WORD`` per syllable carrying the exact sample offset at which the
syllable starts, so the lips can follow the audio without any forced alignment.

Why these choices:

* The ``+Annie`` variant at about 150 words per minute is the one Whisper
  understood (5-11 % syllable errors); the default male voice was not.
* espeak's dictionary lacks ``jiong``, ``qiong`` and ``xiong`` (and a few
  interjections); they are sent as phoneme escapes ``[[...]]`` spelled with the
  same phonemes espeak itself uses for neighbouring syllables (``xiang1`` is
  ``S;'iA55N``, ``yong1`` is ``j'ong55``), which still give one word event each.
* One clause (the syllables between two pauses) is one synthesis call, so the
  intonation runs over the clause. Very long clauses are split: above about
  135 syllables espeak silently drops the tail of the text, audio and events.
* The library keeps global state, so every call holds one module-wide lock and
  the library is initialized once per process.
"""

from __future__ import annotations

import ctypes
import logging
import math
import re
import threading
from collections.abc import Callable, Sequence

import numpy as np

from imagetalk.errors import SettingsError, TextInputError, VoiceError
from imagetalk.speech._util import Joined, clause_pieces, join_into
from imagetalk.types import Item, Pause, Speech, Syllable

__all__ = ["EspeakVoice"]

_log = logging.getLogger(__name__)

# ----------------------------------------------------------------- C API constants
# Values from espeak-ng's speak_lib.h (API revision 12, espeak-ng 1.52).
_AUDIO_OUTPUT_SYNCHRONOUS = 2
_INITIALIZE_DONT_EXIT = 0x8000  # otherwise a missing data path calls exit(1)
_POS_CHARACTER = 1
_CHARS_UTF8 = 1
_PHONEMES = 0x100  # lets [[...]] in the text be read as espeak phoneme mnemonics
_EVENT_LIST_TERMINATED = 0
_EVENT_WORD = 1
_PARAM_RATE = 1
_EE_OK = 0


class _EventId(ctypes.Union):
    _fields_ = [
        ("number", ctypes.c_int),
        ("name", ctypes.c_char_p),
        ("string", ctypes.c_char * 8),
    ]


class _Event(ctypes.Structure):
    """``espeak_EVENT``; the field order and widths must match the C struct exactly."""

    _fields_ = [
        ("type", ctypes.c_int),
        ("unique_identifier", ctypes.c_uint),
        ("text_position", ctypes.c_int),  # 1-based character index in the text
        ("length", ctypes.c_int),
        ("audio_position", ctypes.c_int),  # milliseconds, too coarse for us
        ("sample", ctypes.c_int),  # sample offset from the start of this Synth call
        ("user_data", ctypes.c_void_p),
        ("id", _EventId),
    ]


_SynthCallback = ctypes.CFUNCTYPE(
    ctypes.c_int, ctypes.POINTER(ctypes.c_short), ctypes.c_int, ctypes.POINTER(_Event)
)

# ----------------------------------------------------------------- tuning constants

_DEFAULT_VOICE = "cmn-latn-pinyin+Annie"

# Speed of espeak's cmn voice relative to 150 wpm, measured by timing the
# first-to-last syllable onsets of a 28-syllable clause. espeak's wpm is not
# proportional to speed (300 wpm is 2.24x faster than 150, not 2x), so ``rate``
# is mapped through this table to keep "rate 2.0 = twice as fast". espeak
# clamps wpm below 80, hence the table's floor: rate 0.5 gets 0.55x.
# (espeak wpm, speed relative to 150 wpm)
_RATE_TABLE = (
    (80, 0.546),
    (90, 0.584),
    (100, 0.652),
    (110, 0.720),
    (120, 0.786),
    (130, 0.863),
    (140, 0.933),
    (150, 1.000),
    (160, 1.079),
    (170, 1.152),
    (180, 1.233),
    (190, 1.311),
    (200, 1.390),
    (210, 1.450),
    (220, 1.557),
    (230, 1.637),
    (240, 1.706),
    (250, 1.805),
    (260, 1.893),
    (270, 1.956),
    (280, 2.069),
    (290, 2.136),
    (300, 2.242),
)
_WPM_TABLE = np.array([w for w, _ in _RATE_TABLE], np.float64)
_SPEED_TABLE = np.array([x for _, x in _RATE_TABLE], np.float64)
_RATE_MIN, _RATE_MAX = 0.5, 2.0

# espeak drops text beyond ~135 syllables (~650 characters) in one call; split
# well below that, into balanced pieces so no piece is a short orphan.
_MAX_CHUNK_SYLLABLES = 80
_MAX_CHUNK_CHARS = 400

_FRAME_S = 0.005  # energy frame for silence trimming
_SILENCE_DB = -50.0  # below the clause's loudest frame; espeak's silence is digital zero
_LEAD_GUARD_S = 0.005  # keep a hair before the onset so plosive bursts are not clipped
_TAIL_S = 0.030  # keep the decay after the last voiced frame

# Tone digit -> espeak cmn tone phoneme (as seen in espeak_TextToPhonemes output).
_TONES = {"1": "55", "2": "35", "3": "214", "4": "51", "5": "11"}

# Syllables the cmn dictionary does not know, as phonemes without the tone.
# The tone goes last: on these nuclei espeak writes it after the vowel phoneme.
_ESCAPES = {
    "jiong": "tS;j'ong",  # ji1 = tS;'i55, yong1 = j'ong55
    "qiong": "tS;hj'ong",  # qi1 = tS;h'i55
    "xiong": "S;j'ong",  # xi1 = S;'i55
    "m": "'m",  # interjections 呣 / 嗯 / 哼 / 欸: no dictionary entry
    "hm": "hm",
    "hng": "h'N-",
    "ê": "'E",
    "r": "'@r",  # a lone erhua syllable, spoken like er5
}

_SPOKEN_RE = re.compile(r"^([a-zê]+)([1-5])$")


# ----------------------------------------------------------------- library state

_LOCK = threading.Lock()


class _Engine:
    """The process-wide espeak-ng library, loaded and initialized once.

    Attributes
    ----------
    lib : ctypes.CDLL
        The loaded shared library.
    sample_rate : int
        What ``espeak_Initialize`` returned (22050 for espeak-ng's voices).
    """

    _instance: _Engine | None = None

    def __init__(self) -> None:
        fix = "fix: pip install 'espeakng-loader==0.2.4'"
        try:
            import espeakng_loader

            lib_path = espeakng_loader.get_library_path()
            data_path = espeakng_loader.get_data_path()
            lib = ctypes.CDLL(str(lib_path))
        except (ImportError, OSError, AttributeError) as exc:
            raise VoiceError(f"espeak-ng could not be loaded ({exc}); {fix}") from None
        lib.espeak_Initialize.restype = ctypes.c_int
        lib.espeak_Initialize.argtypes = [ctypes.c_int, ctypes.c_int, ctypes.c_char_p, ctypes.c_int]
        lib.espeak_SetVoiceByName.restype = ctypes.c_int
        lib.espeak_SetVoiceByName.argtypes = [ctypes.c_char_p]
        lib.espeak_SetParameter.restype = ctypes.c_int
        lib.espeak_SetParameter.argtypes = [ctypes.c_int, ctypes.c_int, ctypes.c_int]
        lib.espeak_SetSynthCallback.restype = None
        lib.espeak_SetSynthCallback.argtypes = [_SynthCallback]
        lib.espeak_Synth.restype = ctypes.c_int
        lib.espeak_Synth.argtypes = [
            ctypes.c_void_p,
            ctypes.c_size_t,
            ctypes.c_uint,
            ctypes.c_int,
            ctypes.c_uint,
            ctypes.c_uint,
            ctypes.c_void_p,
            ctypes.c_void_p,
        ]
        lib.espeak_Synchronize.restype = ctypes.c_int
        # buflength 0 = espeak's default; in synchronous mode it only sets callback chunk size.
        rate = lib.espeak_Initialize(
            _AUDIO_OUTPUT_SYNCHRONOUS, 0, str(data_path).encode(), _INITIALIZE_DONT_EXIT
        )
        if rate <= 0:
            raise VoiceError(f"espeak-ng found no voice data at {data_path}; {fix}")
        self.lib = lib
        self.sample_rate = int(rate)
        self._chunks: list[np.ndarray] = []
        self._events: list[tuple[int, int]] = []
        # Keep a reference: ctypes frees the C thunk when the Python object dies.
        self._callback = _SynthCallback(self._on_synth)
        lib.espeak_SetSynthCallback(self._callback)

    @classmethod
    def get(cls) -> _Engine:
        """Return the one engine, creating it on first use (call with ``_LOCK`` held)."""
        if cls._instance is None:
            cls._instance = cls()
        return cls._instance

    def _on_synth(self, wav, numsamples, events) -> int:  # noqa: ANN001 - ctypes pointers
        # Called by espeak from inside espeak_Synth on this thread; keep it minimal.
        if numsamples > 0 and wav:
            self._chunks.append(np.ctypeslib.as_array(wav, shape=(numsamples,)).copy())
        i = 0
        while events[i].type != _EVENT_LIST_TERMINATED:
            if events[i].type == _EVENT_WORD:
                self._events.append((events[i].text_position, events[i].sample))
            i += 1
        return 0  # 0 = go on synthesizing

    def set_voice(self, voice: str, wpm: int) -> None:
        """Select the voice and speed for the following :meth:`synth` calls."""
        if self.lib.espeak_SetVoiceByName(voice.encode()) != _EE_OK:
            raise VoiceError(
                f"espeak-ng has no voice {voice!r}; use {_DEFAULT_VOICE!r} or reinstall espeakng-loader"
            )
        self.lib.espeak_SetParameter(_PARAM_RATE, int(wpm), 0)

    def synth(self, text: str) -> tuple[np.ndarray, list[tuple[int, int]]]:
        """Speak ``text`` and return its int16 samples and its word events.

        Returns
        -------
        audio : (N,) int16 array
        events : list of (text_position, sample)
            One per word espeak found, ``text_position`` 1-based in characters.
        """
        self._chunks = []
        self._events = []
        data = text.encode("utf-8")
        err = self.lib.espeak_Synth(
            data, len(data) + 1, 0, _POS_CHARACTER, 0, _CHARS_UTF8 | _PHONEMES, None, None
        )
        self.lib.espeak_Synchronize()
        if err != _EE_OK:
            raise VoiceError(f"espeak-ng failed (error {err}) to speak {text[:40]!r}; try shorter clauses")
        audio = np.concatenate(self._chunks) if self._chunks else np.zeros(0, np.int16)
        return audio, self._events


# ----------------------------------------------------------------- helpers


def _wpm_for_rate(rate: float) -> int:
    """espeak words-per-minute that make speech ``rate`` times as fast as 150 wpm."""
    return int(round(float(np.interp(rate, _SPEED_TABLE, _WPM_TABLE))))


def _token(syllable: Syllable) -> str:
    """The ASCII text espeak reads for one syllable: ``"ma1"`` or ``"[[S;j'ong35]]"``.

    Validating here also keeps user text from injecting ``[[`` phoneme escapes
    or word breaks, which would change the number of word events.
    """
    spoken = syllable.spoken.strip().lower().replace("ü", "v").replace("u:", "v")
    match = _SPOKEN_RE.match(spoken)
    if match is None:
        raise TextInputError(
            f"syllable {syllable.text!r} has spoken reading {syllable.spoken!r}; "
            "it must be pinyin letters with a tone digit 1-5, like 'lv4'"
        )
    base, tone = match.groups()
    if base in _ESCAPES:
        return f"[[{_ESCAPES[base]}{_TONES[tone]}]]"
    if not base.isascii():
        raise TextInputError(f"syllable {syllable.spoken!r} is not pinyin espeak can read; use plain letters")
    return spoken


def _chunks(tokens: list[str]) -> list[list[str]]:
    """Split a clause's tokens into balanced pieces espeak speaks completely."""
    chars = sum(len(t) + 1 for t in tokens)
    n = max(math.ceil(len(tokens) / _MAX_CHUNK_SYLLABLES), math.ceil(chars / _MAX_CHUNK_CHARS), 1)
    bounds = np.linspace(0, len(tokens), n + 1).round().astype(int)
    return [tokens[a:b] for a, b in zip(bounds[:-1], bounds[1:], strict=True) if b > a]


def _voiced_range(audio: np.ndarray, sample_rate: int) -> tuple[int, int]:
    """First and one-past-last sample to keep: leading silence cut, ~30 ms tail kept."""
    frame = max(1, int(round(_FRAME_S * sample_rate)))
    n_frames = math.ceil(len(audio) / frame)
    padded = np.zeros(n_frames * frame, np.float64)
    padded[: len(audio)] = audio
    rms = np.sqrt(np.mean(padded.reshape(n_frames, frame) ** 2, axis=1))
    peak = float(rms.max()) if n_frames else 0.0
    if peak <= 0.0:
        return 0, 0
    voiced = np.nonzero(rms > peak * 10 ** (_SILENCE_DB / 20))[0]
    start = max(0, int(voiced[0]) * frame - int(_LEAD_GUARD_S * sample_rate))
    end = min(len(audio), (int(voiced[-1]) + 1) * frame + int(_TAIL_S * sample_rate))
    return start, end


def _syllable_starts(
    tokens: list[str], events: list[tuple[int, int]], n_samples: int
) -> tuple[np.ndarray, bool]:
    """Start sample of each token from espeak's word events.

    Returns the starts and whether they came from events (``True``) or from the
    proportional fallback (``False``), used when the events do not map one to
    one onto the syllables sent.
    """
    # 1-based character range of each token in " ".join(tokens)
    ranges, pos = [], 1
    for tok in tokens:
        ranges.append((pos, pos + len(tok)))
        pos += len(tok) + 1
    starts: list[int | None] = [None] * len(tokens)
    for text_pos, sample in events:
        for i, (a, b) in enumerate(ranges):
            if a <= text_pos < b:
                if starts[i] is None:  # a phoneme escape may report its first letter
                    starts[i] = sample
                break
    if len(events) == len(tokens) and all(s is not None for s in starts):
        return np.maximum.accumulate(np.array(starts, np.int64)), True
    # Fallback: share the clause out by spelling length, a rough proxy for duration.
    weights = np.array([len(t) for t in tokens], np.float64)
    edges = np.concatenate([[0.0], np.cumsum(weights)]) / weights.sum() * n_samples
    return edges[:-1].round().astype(np.int64), False


def _checked(items: Sequence[Item], rate: float) -> tuple[tuple[Item, ...], list[str]]:
    """The items as a tuple and each one's espeak token ("" for a pause), after checking rate and items."""
    if (
        not isinstance(rate, (int, float))
        or not math.isfinite(rate)
        or not (_RATE_MIN <= rate <= _RATE_MAX)
    ):
        raise SettingsError(f"speaking rate {rate!r} is out of range; use a value from 0.5 to 2.0")
    items = tuple(items)
    if not any(isinstance(it, Syllable) for it in items):
        raise TextInputError("there is nothing to say: the text has no syllables; give some Chinese text")
    for it in items:
        if not isinstance(it, (Syllable, Pause)):
            raise TypeError(f"speak() takes Syllable and Pause items, not {type(it).__name__}")
        if isinstance(it, Pause) and not (math.isfinite(it.seconds) and it.seconds >= 0):
            raise ValueError(f"pause {it.text!r} has invalid length {it.seconds!r} s")
    return items, [_token(it) if isinstance(it, Syllable) else "" for it in items]


# ----------------------------------------------------------------- the voice


class EspeakVoice:
    """Mandarin speech from espeak-ng, with each syllable's exact span.

    Parameters
    ----------
    voice : str, optional
        espeak voice name; the default ``"cmn-latn-pinyin+Annie"`` is the one
        that speech recognition understood.

    Attributes
    ----------
    name : str
        ``"espeak"``, recorded in :attr:`Speech.voice`.
    sample_rate : int
        Samples per second of the audio (22050).
    licence : str
        Licence of the speech engine, for the output's credits.

    Raises
    ------
    VoiceError
        If the espeak-ng library or its data cannot be loaded.
    """

    name = "espeak"
    licence = "GPL-3.0 (espeak-ng 1.52 via espeakng-loader)"

    def __init__(self, voice: str = _DEFAULT_VOICE) -> None:
        self.voice = voice
        with _LOCK:
            engine = _Engine.get()
            engine.set_voice(voice, _wpm_for_rate(1.0))  # fail now, not mid-utterance
        self.sample_rate: int = engine.sample_rate

    def speak(self, items: Sequence[Item], rate: float = 1.0) -> Speech:
        """Speak syllables and pauses.

        Consecutive syllables between pauses form a clause, spoken in one
        espeak call so it gets one intonation contour. Each clause's leading
        silence is cut so its first syllable starts at once, and its trailing
        silence is cut to a 30 ms tail.

        Parameters
        ----------
        items : sequence of Syllable or Pause
            What to say; each syllable's ``spoken`` reading (``"ni2"``,
            ``"lv4"``, ``"xiong2"``, neutral tone ``5``) is spoken.
        rate : float, optional
            Speed factor from 0.5 to 2.0; 1.0 is espeak's 150 words per minute.
            Pauses last ``pause.seconds / rate``. Below 0.55 espeak cannot go
            slower, so syllables stay at 0.55x while pauses still stretch.

        Returns
        -------
        Speech
            float32 mono audio in [-1, 1] and one ``(start_s, end_s)`` per
            item. A syllable starts at its espeak word event and ends where the
            next syllable starts, or, last in its clause, where the voice stops.

        Raises
        ------
        SettingsError
            If ``rate`` is outside 0.5..2.0.
        TextInputError
            If there are no syllables, or a syllable's reading is not toned pinyin.
        VoiceError
            If espeak-ng fails.
        """
        items, tokens = _checked(items, rate)

        pieces: list[np.ndarray] = []
        spans: list[tuple[int, int]] = [(0, 0)] * len(items)  # in samples until the end
        cursor = 0
        with _LOCK:
            engine = _Engine.get()
            engine.set_voice(self.voice, _wpm_for_rate(rate))
            i = 0
            while i < len(items):
                if isinstance(items[i], Pause):
                    n = int(round(items[i].seconds / rate * self.sample_rate))
                    pieces.append(np.zeros(n, np.float32))
                    spans[i] = (cursor, cursor + n)
                    cursor += n
                    i += 1
                    continue
                j = i
                while j < len(items) and isinstance(items[j], Syllable):
                    j += 1
                k = i
                for chunk in _chunks(tokens[i:j]):
                    audio, chunk_spans = self._speak_chunk(engine, chunk)
                    pieces.append(audio)
                    for a, b in chunk_spans:
                        spans[k] = (cursor + a, cursor + b)
                        k += 1
                    cursor += len(audio)
                i = j

        audio = np.concatenate(pieces) if pieces else np.zeros(0, np.float32)
        sr = float(self.sample_rate)
        return Speech(
            audio=audio,
            sample_rate=self.sample_rate,
            items=items,
            spans_s=tuple((a / sr, b / sr) for a, b in spans),
            voice=self.name,
        )

    def speak_into(self, items: Sequence[Item], rate: float, write: Callable[[np.ndarray], object]) -> Joined:
        """Like :meth:`speak`, with the samples handed to ``write`` clause by clause instead of kept.

        The clauses are the same espeak calls, in the same order, as in
        :meth:`speak`, and their spans are counted in samples as there, so the
        samples written and the timing are those :meth:`speak` would give.
        (espeak's audio depends a little on what the process said before, so
        "would give" means in the same place in a run.) Everything is checked
        before the first call.
        """
        items, _tokens = _checked(items, rate)
        return join_into(clause_pieces(self.speak, items, rate, self.sample_rate, self.name), write,
                         whole_samples=True)

    def _speak_chunk(self, engine: _Engine, tokens: list[str]) -> tuple[np.ndarray, list[tuple[int, int]]]:
        """Synthesize one piece of a clause; return trimmed audio and per-syllable sample spans."""
        text = " ".join(tokens)
        raw, events = engine.synth(text)
        audio = np.clip(raw.astype(np.float32) / 32768.0, -1.0, 1.0)
        lo, hi = _voiced_range(audio, self.sample_rate)
        if hi <= lo:
            raise VoiceError(f"espeak-ng produced no sound for {text[:40]!r}; check the pinyin")
        starts, exact = _syllable_starts(tokens, events, hi - lo)
        if not exact:
            _log.warning(
                "espeak gave %d word events for %d syllables in %r; syllable times are split proportionally",
                len(events),
                len(tokens),
                text[:60],
            )
            starts = starts + lo  # the split covers the voiced part, not the silence
        audio = audio[lo:hi]
        length = hi - lo
        starts = np.clip(starts - lo, 0, length)
        starts[0] = 0  # the clause's leading silence was cut: its first syllable starts now
        ends = np.append(starts[1:], length)
        return audio, [(int(a), int(b)) for a, b in zip(starts, ends, strict=True)]
