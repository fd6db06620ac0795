"""A face that speaks the user's own recording: the recording, its transcript, and where each syllable lies.

    recording + transcript -> our voice reads the transcript -> alignment -> Speech -> timeline -> video

Part of the composition layer beside :mod:`imagetalk.pipeline`: the media stage reads the recording, the text
and speech stages read the transcript aloud (every syllable's span in that reading is exact), and the
alignment (:mod:`imagetalk.speech.align`) carries those spans over to the recording. The video's sound is
the recording's own samples, at its own rate, its whole length.
"""

from __future__ import annotations

import os
import tempfile
import wave

import numpy as np

from imagetalk import pipeline
from imagetalk.errors import RecordingError
from imagetalk.media.recording import Recording, read_recording
from imagetalk.settings import Settings
from imagetalk.text.syllables import to_items
from imagetalk.types import ExpressionPool, Face, Pause, Speech, Syllable, Timeline

__all__ = ["recorded_speech", "transcript_of", "say_recording", "replay_recording", "MIN_MATCH", "READING_VOICE"]

#: Below this match the transcript clearly is not what the recording says. The match is the alignment's
#: (:attr:`imagetalk.speech.align.Alignment.match`, which alone cannot tell a wrong sentence of the same length
#: from the right one), and, where the recogniser is installed, the share of the transcript's syllables heard
#: in the recording's first 20 s. Our two voices' three sentences, each given its own transcript and the two
#: others': all six right ones 0.61-0.96, all twelve wrong ones 0.00-0.47; the real clip 0.84.
MIN_MATCH = 0.5
#: The voice that reads the transcript for the alignment, unless the settings name another. Measured on the one
#: real recording we have (a woman, 3.5 s): read by espeak, the lips of the video followed her sound with a
#: correlation of 0.53 (our own voice's video of the same text: 0.53); read by the neural voice, 0.35. And it
#: reads ten times faster.
READING_VOICE = "espeak"


def recorded_speech(path: str | os.PathLike[str], text: str | None, reading_voice: str = READING_VOICE,
                    max_s: float | None = None) -> tuple[Speech, float]:
    """The recording at ``path`` as :class:`Speech`, each syllable of ``text`` placed where it is said.

    Parameters
    ----------
    path : path
        A sound file or a video with sound (:func:`imagetalk.media.recording.read_recording`).
    text : str or None
        The transcript, Traditional or Simplified. None: recognised (:func:`imagetalk.speech.recognise.recognise`,
        the ``[listen]`` extra), and the recognised words are the syllables' text in the timeline.
    reading_voice : str
        The voice that reads the transcript for the alignment.
    max_s : float, optional
        A shorter longest recording than the reader's own (30 minutes), in seconds: the web page takes less.

    Returns
    -------
    (Speech, float)
        The speech, whose audio is the recording's own samples, and the transcript's match (0 to 1).

    Raises
    ------
    RecordingError
        If the recording cannot be used, there is no transcript, or the transcript clearly does not match it.
    """
    from imagetalk.speech.align import align_spans
    from imagetalk.speech.recognise import recognise

    recording = read_recording(path)
    if max_s is not None and recording.duration_s > max_s:  # before the slow work, recognition and alignment
        raise RecordingError(f"recording {recording.name!r} lasts {recording.duration_s / 60:.1f} minutes, more than "
                             f"the {max_s / 60:g} allowed here; cut it into parts")
    given = text is not None and bool(text.strip())
    if not given:
        text = recognise(path)  # a one-line error naming the extra if the recogniser is not installed
    reading = pipeline.speak(text, reading_voice)
    syllables = [isinstance(item, Syllable) for item in reading.items]
    alignment = align_spans(recording.samples, recording.sample_rate, reading.audio, reading.sample_rate,
                            reading.spans_s, syllables)
    match = alignment.match
    if given and match >= MIN_MATCH:
        match = min(match, _heard_share(recording, reading.items, alignment.spans_s))
    if match < MIN_MATCH:
        raise RecordingError(f"the transcript does not match {recording.name!r} (match {match:.2f} of 1, below "
                             f"{MIN_MATCH}); check that --text is what the recording says")
    return _as_speech(recording, reading.items, alignment.spans_s), match


#: How much of the recording the recogniser checks a given transcript against, seconds from its start.
_CHECKED_S = 20.0


def _heard_share(recording: Recording, items, spans_s) -> float:
    """The share of the transcript's syllables in the recording's first 20 s that the recogniser hears there
    (toneless, one minus their edit distance over their count); 1 where the recogniser is not installed.

    The alignment's own score cannot tell a wrong sentence of the same length and rhythm from the right one,
    as any path fits somewhat; words heard can. Our voices' right transcripts were heard at 86-100 %, other
    sentences at 0-30 %.
    """
    from imagetalk.speech.recognise import recognise, recogniser_installed

    if not recogniser_installed():
        return 1.0
    end_s = min(recording.duration_s, _CHECKED_S)
    said = [item.spoken.rstrip("12345") for item, (start, _end) in zip(items, spans_s, strict=True)
            if isinstance(item, Syllable) and start < end_s - 0.1]
    if not said:
        return 1.0
    with tempfile.TemporaryDirectory(prefix="imagetalk-heard-") as folder:
        window = os.path.join(folder, "start.wav")
        samples = recording.samples[: int(end_s * recording.sample_rate)]
        with wave.open(window, "wb") as out:
            out.setnchannels(1)
            out.setsampwidth(2)
            out.setframerate(recording.sample_rate)
            out.writeframes((np.clip(samples, -1.0, 1.0) * 32767).astype("<i2").tobytes())
        try:
            heard_text = recognise(window)
        except RecordingError:  # no words heard at all
            return 0.0
    heard = [item.spoken.rstrip("12345") for item in to_items(heard_text) if isinstance(item, Syllable)]
    return max(0.0, 1.0 - _edit_distance(heard, said) / len(said))


def _edit_distance(a: list[str], b: list[str]) -> int:
    row = list(range(len(b) + 1))
    for i, x in enumerate(a, 1):
        previous, row[0] = row[0], i
        for j, y in enumerate(b, 1):
            previous, row[j] = row[j], min(row[j] + 1, row[j - 1] + 1, previous + (x != y))
    return row[-1]


def transcript_of(speech: Speech) -> str:
    """The syllables' text with the punctuation between them: the words recognised in a recording, shown to be
    corrected and given back as its transcript (the punctuation keeps the reading's pauses where they were heard).
    """
    return "".join(item.text for item in speech.items if isinstance(item, Syllable | Pause))


def _as_speech(recording: Recording, items, spans_s) -> Speech:
    return Speech(recording.samples, recording.sample_rate, tuple(items), tuple(spans_s),
                  f"recording:{recording.name}")


def say_recording(face: Face, path: str | os.PathLike[str], text: str | None, settings: Settings = Settings(),
                  seed: int = 0, pool: ExpressionPool | None = None, reading_voice: str = READING_VOICE
                  ) -> pipeline.Video:
    """Make ``face`` speak the recording at ``path``, whose transcript is ``text``: the Python API in one call.

    The timing rules, life, emotions and exports work as for a text. ``reading_voice`` reads the transcript
    for the alignment: name the voice that spoke the recording, if it is one of ours.
    """
    speech, _match = recorded_speech(path, text, reading_voice)
    timeline = pipeline.animate(speech, settings, seed)
    return pipeline.video_of(face, speech, timeline, settings, pool)


def replay_recording(face: Face, path: str | os.PathLike[str], timeline: Timeline, settings: Settings = Settings(),
                     pool: ExpressionPool | None = None) -> pipeline.Video:
    """A saved timeline drawn over the recording's sound (``--from-timeline`` with ``--audio``): no alignment."""
    recording = read_recording(path)
    return pipeline.video_of(face, _as_speech(recording, (), ()), timeline, settings, pool)
