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

The library itself is driven in :mod:`imagetalk.speech.espeak_engine`; what is
sent to it and how its answer is read, in :mod:`imagetalk.speech.espeak_text`.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence

import numpy as np

from imagetalk.errors import VoiceError
from imagetalk.speech._util import Joined, at_loudness, clause_pieces, join_into
from imagetalk.speech.espeak_engine import _DEFAULT_VOICE, _LOCK, _Engine
from imagetalk.speech.espeak_text import _checked, _chunks, _syllable_starts, _voiced_range, _wpm_for_rate
from imagetalk.types import Item, Pause, Speech, Syllable

__all__ = ["EspeakVoice"]

_log = logging.getLogger(__name__)
#: Brings espeak's everyday speech from -18.5 to -16 LUFS, one loudness with the other voices
#: (pyloudnorm over tools/kokoro_gains.py's eight sentences); peaks 0.92 after it.
ESPEAK_GAIN_DB = 2.5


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
        audio = at_loudness(audio[lo:hi], ESPEAK_GAIN_DB)
        length = hi - lo
        starts = np.clip(starts - lo, 0, length)
        starts[0] = 0  # the clause's leading silence was cut: its first syllable starts now
        ends = np.append(starts[1:], length)
        return audio, [(int(a), int(b)) for a, b in zip(starts, ends, strict=True)]
