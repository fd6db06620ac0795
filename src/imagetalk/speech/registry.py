"""Voices by name: the ``Voice`` interface, ``get_voice``, ``list_voices`` and clause-wise speaking.

Names: ``"neural"`` (FastSpeech2 + MB-MelGAN on Baker, 24 kHz, fetched by pip on
first use), ``"espeak"`` (espeak-ng, 22.05 kHz, fast, robotic) and
``"pool:DIR"`` (the paper's pool of recorded syllables in folder DIR).
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol, runtime_checkable

import numpy as np

from imagetalk.errors import VoiceError
from imagetalk.speech._util import Joined, check_items, check_rate, clause_pieces, join_into
from imagetalk.types import Item, Speech

__all__ = ["Voice", "VoiceInfo", "VOICE_NAMES", "DEFAULT_VOICE", "get_voice", "list_voices", "speak_clauses",
           "speak_into"]

_log = logging.getLogger(__name__)

#: The names :func:`get_voice` knows; ``pool:DIR`` takes a folder.
VOICE_NAMES = ("neural", "espeak", "pool:DIR")
#: The voice to use when none is chosen.
DEFAULT_VOICE = "neural"


@runtime_checkable
class Voice(Protocol):
    """What every voice provides.

    Attributes
    ----------
    name : str
        Recorded in :attr:`Speech.voice`.
    sample_rate : int
        Samples per second of the audio it makes.
    licence : str
        Licence of the engine and its data, for the output's credits.
    """

    name: str
    sample_rate: int
    licence: str

    def speak(self, items: Sequence[Item], rate: float = 1.0) -> Speech:
        """Speak syllables (their ``spoken`` readings) and pauses; one span per item."""
        ...


@dataclass(frozen=True)
class VoiceInfo:
    """One line of ``imagetalk voices``.

    Attributes
    ----------
    name : str
        What to pass to ``--voice``.
    installed : bool
        Whether it can speak now without downloading anything.
    sample_rate : int
        Samples per second (0 if it depends on the files, as for a pool not given).
    licence : str
        Licence of the engine and its data.
    note : str
        One line on what it is or how to install it.
    """

    name: str
    installed: bool
    sample_rate: int
    licence: str
    note: str


def _unknown(name: str) -> VoiceError:
    return VoiceError(f"unknown voice {name!r}; use one of: {', '.join(VOICE_NAMES)}")


def get_voice(name: str, fallback: bool = True) -> Voice:
    """The voice called ``name``.

    Parameters
    ----------
    name : str
        ``"neural"``, ``"espeak"`` or ``"pool:DIR"``.
    fallback : bool
        If the neural voice's models cannot be fetched (offline), log one
        warning and return the espeak voice instead of failing.

    Raises
    ------
    VoiceError
        If the name is unknown (the message lists the known ones), or the voice
        cannot be loaded.
    """
    if not isinstance(name, str):
        raise _unknown(repr(name))
    key = name.strip()
    if key == "espeak":
        from imagetalk.speech.espeak import EspeakVoice

        return EspeakVoice()
    if key == "neural":
        from imagetalk.speech.neural import NeuralVoice

        try:
            return NeuralVoice()
        except VoiceError as exc:
            if not fallback:
                raise
            _log.warning("neural voice unavailable (%s); speaking with espeak instead", exc)
            from imagetalk.speech.espeak import EspeakVoice

            return EspeakVoice()
    if key.startswith("pool:"):
        folder = key[len("pool:"):]
        if not folder:
            raise VoiceError("voice 'pool:' needs a folder: use pool:DIR, e.g. pool:./my_syllables")
        from imagetalk.speech.pool import PoolVoice

        return PoolVoice(folder)
    raise _unknown(name)


def list_voices(pools: Sequence[str | Path] = ()) -> list[VoiceInfo]:
    """The voices, whether each is installed, its sample rate and licence (for ``imagetalk voices``).

    Nothing is downloaded or loaded: "installed" means the neural voice's
    wheel is in the cache and the espeak-ng library is present.

    Parameters
    ----------
    pools : sequence of path
        Pool folders to describe as well; without any, one generic ``pool:DIR`` line is given.
    """
    from imagetalk.speech.espeak import EspeakVoice
    from imagetalk.speech.neural import NEURAL_LICENCE, SAMPLE_RATE, neural_weights_path

    wheel = neural_weights_path()
    out = [VoiceInfo("neural", wheel.is_file(), SAMPLE_RATE, NEURAL_LICENCE,
                     "natural female voice (FastSpeech2 + MB-MelGAN); default" if wheel.is_file()
                     else f"fetched by pip on first use (40 MB) into {wheel.parent}")]
    try:
        import espeakng_loader

        espeak_ok = Path(espeakng_loader.get_library_path()).is_file()
    except (ImportError, OSError, AttributeError):
        espeak_ok = False
    out.append(VoiceInfo("espeak", espeak_ok, 22050, EspeakVoice.licence,
                         "fast, robotic; the test voice" if espeak_ok else "pip install espeakng-loader"))
    from imagetalk.speech.pool import POOL_NOTE, check_pool

    if not pools:
        out.append(VoiceInfo("pool:DIR", False, 0, "that of the recordings", POOL_NOTE))
    for folder in pools:
        report = check_pool(folder)
        out.append(VoiceInfo(f"pool:{folder}", report.usable, report.sample_rate, report.licence, report.summary()))
    return out


def speak_clauses(voice: Voice, items: Sequence[Item], rate: float = 1.0) -> Iterator[Speech]:
    """Speak clause by clause, so playback can start before the whole text is made.

    Each piece holds a clause and the pauses after it, with spans starting at
    0; the pieces play back to back and :func:`~imagetalk.speech.join_speech`
    makes one Speech of them. Memory stays flat for long texts because only one
    clause is being made at a time. Uses the voice's own ``speak_clauses`` if
    it has one (the neural voice also cuts long clauses).
    """
    own = getattr(voice, "speak_clauses", None)
    if callable(own):
        return own(items, rate)
    rate = check_rate(rate)
    items = check_items(items)
    return clause_pieces(voice.speak, items, rate, voice.sample_rate, voice.name)


def speak_into(voice: Voice, items: Sequence[Item], rate: float, write: Callable[[np.ndarray], object]) -> Joined:
    """Speak with the samples handed to ``write`` clause by clause instead of kept: for texts of any length.

    Only one clause is in memory at a time. Uses the voice's own
    ``speak_into`` if it has one (espeak and the pool: they count a whole
    text's spans in samples, and give exactly what their ``speak`` would),
    else joins :func:`speak_clauses` as :func:`~imagetalk.speech.join_speech`
    does (exactly the neural voice's ``speak``, which is made that way). Input
    is checked before anything is written.

    Returns
    -------
    Joined
        The items, their spans and the number of samples written.
    """
    own = getattr(voice, "speak_into", None)
    if callable(own):
        return own(items, rate, write)
    return join_into(speak_clauses(voice, items, rate), write)
