"""The espeak-ng C library, driven through :mod:`ctypes`: loaded and initialized once per process.

espeak-ng 1.52 (shared library and data from the ``espeakng-loader`` wheel,
GPL-3.0). In synchronous mode ``espeak_Synth`` calls back with the samples
and one ``espeakEVENT_WORD`` per word, each with the exact sample offset at
which the word starts. The library keeps global state, so every use holds
the module-wide :data:`_LOCK`.
"""

from __future__ import annotations

import ctypes
import threading

import numpy as np

from imagetalk.errors import VoiceError

__all__: list[str] = []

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

# The voice speech recognition understood best (see imagetalk.speech.espeak).
_DEFAULT_VOICE = "cmn-latn-pinyin+Annie"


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

