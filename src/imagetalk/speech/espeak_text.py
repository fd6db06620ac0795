"""What the espeak voice sends espeak-ng, and how it reads the answer: tokens, speed, pieces, timing.

* espeak's dictionary lacks ``jiong``, ``qiong`` and ``xiong`` (and a few
  interjections); they are sent as phoneme escapes ``[[...]]`` spelled with the
  same phonemes espeak itself uses for neighbouring syllables.
* espeak's words per minute are not proportional to speed, so ``rate`` goes
  through a measured table.
* Above about 135 syllables espeak silently drops the tail of the text, audio
  and events, so long clauses are cut into balanced pieces well below that.
* Each piece's leading silence is cut and its tail kept to about 30 ms;
  syllables start at espeak's word events, or, when those do not match the
  syllables sent, are shared out by spelling length.
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence

import numpy as np

from imagetalk.errors import SettingsError, TextInputError
from imagetalk.types import Item, Pause, Syllable

__all__: list[str] = []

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

