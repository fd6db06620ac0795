"""Speech: syllables and pauses to audio, with the exact span of every item.

Voices (``get_voice(name)``): ``"neural"`` (natural, the default), ``"espeak"``
(fast, for tests) and ``"pool:DIR"`` (the paper's pool of recorded syllables);
:func:`voices` describes each (licence, sample rate, installed or not) from the
registry in :mod:`imagetalk.speech.registry`. Each has
``speak(items, rate=1.0) -> Speech``; :func:`speak_clauses` yields the speech
clause by clause so playback can start early, and :func:`speak_into` hands the
samples over clause by clause (long texts, in little memory).
"""

from imagetalk.speech._util import Joined, join_into, join_speech
from imagetalk.speech.catalogue import ListedVoice, VoiceGroup, voice_groups
from imagetalk.speech.neural import ensure_neural_weights, keep_head_vocoder, set_neural_threads
from imagetalk.speech.pinyin import baker_phones, base_syllables, toned_syllables
from imagetalk.speech.pool import PoolReport, build_pool, check_pool
from imagetalk.speech.registry import (
    DEFAULT_VOICE,
    VOICE_NAMES,
    Voice,
    VoiceInfo,
    VoiceSpec,
    check_voice_name,
    fetch_weights,
    get_voice,
    list_voices,
    register,
    speak_clauses,
    speak_into,
    voice_names,
    voices,
)
from imagetalk.speech.release import release_voices

__all__ = [
    "DEFAULT_VOICE",
    "Voice",
    "VoiceSpec",
    "voices",
    "voice_names",
    "check_voice_name",
    "get_voice",
    "register",
    "VOICE_NAMES",
    "VoiceInfo",
    "list_voices",
    "voice_groups",
    "VoiceGroup",
    "ListedVoice",
    "speak_clauses",
    "speak_into",
    "release_voices",
    "join_speech",
    "join_into",
    "Joined",
    "ensure_neural_weights",
    "set_neural_threads",
    "keep_head_vocoder",
    "fetch_weights",
    "build_pool",
    "check_pool",
    "PoolReport",
    "baker_phones",
    "base_syllables",
    "toned_syllables",
]
