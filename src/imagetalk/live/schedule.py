"""What the live face does when: speech pieces placed on the clock, emotions, and the one timeline.

Everything the face does is a pose of one *composite* timeline on the player's clock (seconds
since it started):

* blinks, the head pose curve and the perturbation come from
  :func:`~imagetalk.pipeline.idle_timeline`, extended in chunks with the same seed (its schedule is
  a pure function of the seed and the time, so a longer timeline starts exactly like the shorter
  one: extending is seamless);
* the mouth keys of each piece of speech come from :func:`~imagetalk.pipeline.animate` of its
  speech, shifted to the moment its sound is heard;
* the emotions are segments on the same clock that fade in and out, so changing one is a morph.

Composing is incremental, so that a change of utterance costs a frame almost nothing: a piece's
mouth is shifted once, when it starts, and appended to the mouth so far (:func:`~imagetalk.pipeline.concat`
keeps earlier keys, so appending gives what joining them all would); what is too old to change a
pose is cut off with :func:`~imagetalk.pipeline.since` rather than joined again.

This module knows no pygame and no sound device: :meth:`Schedule.place` says which pieces to play
and whether each is queued, and the caller plays them.
"""

from __future__ import annotations

import collections
import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from imagetalk import pipeline
from imagetalk.types import EmotionSegment, MouthKey, Speech, Timeline

__all__ = ["Piece", "Schedule", "KEEP_S", "EMOTION_FADE_S", "EMOTION_STRENGTH"]

#: Mouth, blinks, head keys and emotions older than this are cut from the composite timeline.
KEEP_S = 5.0
#: How long emotions take to fade in and out; the same as the animation stage's.
EMOTION_FADE_S = 0.3
EMOTION_STRENGTH = 0.8
#: The idle timeline is made this much longer whenever fewer than ``_IDLE_MARGIN_S`` seconds remain.
_IDLE_CHUNK_S = 120.0
_IDLE_MARGIN_S = 30.0
_REST = Timeline(0.0, (MouthKey(0.0, "rest"),))


@dataclass(eq=False)
class Piece:
    """One piece of an utterance, ready to play: its sound, and its mouth keys in its own time.

    Attributes
    ----------
    request : int
        The text it was made from (a streamed text gives several pieces).
    first : bool
        Whether it is its text's first piece (its start is the text's latency).
    speech : Speech
        The padded speech.
    timeline : Timeline
        ``pipeline.animate`` of it, from 0.
    samples : (N, channels) int16 array
        The sound, at the output's rate.
    entered_s : float
        ``time.perf_counter()`` when its text was given.
    start_s : float
        When its sound is heard, on the player's clock; set by :meth:`Schedule.place`.
    """

    request: int
    first: bool
    speech: Speech
    timeline: Timeline
    samples: np.ndarray
    entered_s: float
    start_s: float = 0.0

    @property
    def length_s(self) -> float:
        return self.speech.duration_s

    @property
    def end_s(self) -> float:
        return self.start_s + self.length_s


class Schedule:
    """Speech pieces, emotions and idle life on one clock, composed into one timeline.

    Parameters
    ----------
    settings : Settings
        Life (blinks, head, perturbation) and easing of the idle face.
    seed : int
        Blinks, head motion and perturbation pattern.
    emotion : (str, float), optional
        An emotion and its strength held from the start.

    Examples
    --------
    >>> schedule = Schedule(pipeline.Settings(voice="espeak"))
    >>> schedule.timeline(0.0).keys
    (MouthKey(time_s=0.0, shape='rest', weight=1.0),)
    """

    def __init__(self, settings: pipeline.Settings = pipeline.Settings(), seed: int = 0,
                 emotion: tuple[str, float] | None = None) -> None:
        self.settings, self.seed = settings, seed
        self.pending: collections.deque[Piece] = collections.deque()
        #: Pieces whose sound has started (or is queued), in order, until ``KEEP_S`` after their end.
        self.playing: list[Piece] = []
        self.emotion: str | None = emotion[0] if emotion else None
        self.emotion_strength = emotion[1] if emotion else EMOTION_STRENGTH
        self.emotions: list[EmotionSegment] = [EmotionSegment(-1.0, math.inf, *emotion)] if emotion else []
        self.idle = pipeline.idle_timeline(_IDLE_CHUNK_S, settings, seed)
        self._mouth = _REST
        self._timeline: Timeline | None = None
        #: How many times the composite was made (a test checks it is made only on a change).
        self.compositions = 0

    def add(self, piece: Piece) -> None:
        """A piece that is ready: it plays when the one before it is heard (see :meth:`place`)."""
        self.pending.append(piece)

    def place(self, now: float, latency_s: float = 0.0) -> list[tuple[Piece, bool]]:
        """Start, or queue behind the sound playing, each waiting piece that can go now.

        A piece starts at once (heard ``latency_s`` later) when nothing plays; while something plays
        it is queued to start where that ends. The output holds one queued sound, so a piece waits
        while another is already queued.

        Returns
        -------
        list of (Piece, bool)
            The pieces to hand to the output, in order, each with whether it is queued.
        """
        started = []
        while self.pending:
            piece = self.pending[0]
            last = self.playing[-1] if self.playing else None
            queued = last is not None and last.end_s > now
            if queued and last.start_s > now:  # the output's one queue slot is taken
                break
            piece.start_s = last.end_s if queued else now + latency_s
            self.pending.popleft()
            self.playing.append(piece)
            mouth = piece.timeline
            # Only the mouth goes into the composite (the idle timeline has the life): shift no more than that.
            mouth = pipeline.shift(Timeline(mouth.duration_s, mouth.keys, mouth.syllables), piece.start_s)
            self._mouth = pipeline.concat([self._mouth, mouth])
            self._timeline = None
            started.append((piece, queued))
        return started

    def sounding(self, now: float) -> Piece | None:
        """The piece heard at ``now``, if any."""
        for piece in reversed(self.playing):
            if piece.start_s <= now < piece.end_s:
                return piece
        return None

    def busy(self, now: float) -> bool:
        """Whether a piece waits, or one is heard now or later."""
        return bool(self.pending) or any(piece.end_s > now for piece in self.playing)

    def next_emotion(self, now: float) -> str | None:
        """Fade to the next emotion: none, then each of ``pipeline.EMOTIONS`` in turn; return it."""
        cycle = (None, *pipeline.EMOTIONS)
        position = cycle.index(self.emotion) if self.emotion in cycle else 0
        self.emotion = cycle[(position + 1) % len(cycle)]
        # The held one fades out while the next fades in.
        self.emotions = [dataclasses.replace(seg, end_s=min(seg.end_s, now + EMOTION_FADE_S))
                         for seg in self.emotions if seg.end_s > now]
        if self.emotion is not None:
            self.emotions.append(EmotionSegment(now, math.inf, self.emotion, self.emotion_strength))
        self._timeline = None
        return self.emotion

    def timeline(self, now: float) -> Timeline:
        """The composite timeline, good for every pose at ``now`` or later.

        Made again only when something changed (a piece placed, an emotion, the idle timeline
        extended); then everything older than ``KEEP_S`` is cut off.
        """
        if now > self.idle.duration_s - _IDLE_MARGIN_S:
            self.idle = pipeline.idle_timeline(self.idle.duration_s + _IDLE_CHUNK_S, self.settings, self.seed)
            self._timeline = None
        if self._timeline is None:
            self._timeline = self._compose(now)
        return self._timeline

    def _compose(self, now: float) -> Timeline:
        old = now - KEEP_S
        self.playing = [piece for piece in self.playing if piece.end_s > old]
        self.emotions = [seg for seg in self.emotions if seg.end_s > old]
        # `since` keeps every pose from `old` on as it was; dropped pieces started and ended at rest anyway.
        self._mouth = pipeline.since(self._mouth, old)
        life = dataclasses.replace(pipeline.since(self.idle, old), emotions=tuple(self.emotions))
        self.compositions += 1
        return pipeline.with_mouth(life, self._mouth)
