"""The live window: one still face, idle but alive, that speaks what is typed, with sound.

Everything the face does is a :class:`imagetalk.pipeline.FaceView` pose of one
*composite* timeline on one global clock (seconds since the player started):

* blinks, the head pose curve and the perturbation come from
  :func:`~imagetalk.pipeline.idle_timeline`, which is extended in chunks with
  the same seed (its schedule is a pure function of the seed and the time, so a
  longer timeline starts exactly like the shorter one: extending is seamless);
* the mouth keys of each utterance come from :func:`~imagetalk.pipeline.animate`
  of its speech, shifted to the moment its sound starts;
* the emotion (F2) is a list of segments on the same clock, which fade in and
  out, so changing it is a morph.

The frame shown is ``frame_at(clock())``. An utterance's keys are placed at
``T0 = (clock at Channel.play) + output latency``, so ``clock() - T0`` *is* the
audio playback position: pygame has no sample-accurate position API, but the
mixer consumes samples at the nominal rate, so the monotonic clock measured
from ``play()`` tracks the sound to within the device's clock drift (parts per
million). If a frame is dropped, the next one is made for the current time, so
lips and sound stay locked. Pieces of a streamed utterance are queued on the
same channel and start where the previous one ends.

Speech is made in a background thread, so the face keeps moving while the voice
works. Keys: Enter speaks the prompt, Tab switches image, F1 (or M when the
prompt is empty) toggles the mask overlay, F2 cycles emotions, Ctrl+V pastes,
Esc quits. Lines typed in the terminal are spoken too.
"""

from __future__ import annotations

import collections
import contextlib
import dataclasses
import math
import os
import queue
import shutil
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from imagetalk import pipeline
from imagetalk.errors import ImageTalkError
from imagetalk.types import EmotionSegment, MouthKey, Speech, Timeline

__all__ = ["LivePlayer", "LiveStats", "play", "split_inputs", "find_cjk_font", "LEAD_S"]

#: The longest silence before an utterance's sound: as much as the mouth needs to take the first syllable's
#: shape before its sound (paper §4.1 rule 1; ``pipeline.lead_for``), no more.
LEAD_S = 0.1
#: The idle timeline is made this much longer whenever fewer than ``_IDLE_MARGIN_S`` seconds remain.
_IDLE_CHUNK_S = 120.0
_IDLE_MARGIN_S = 30.0
#: Blinks and head keys older than this are left out of the composite timeline.
_KEEP_S = 5.0
#: How long emotions take to fade in and out; the same as the animation stage's.
_EMOTION_FADE_S = 0.3
_EMOTION_STRENGTH = 0.8
_MIXER_RATE = 48000
_MIXER_BUFFER = 512
_BAR_PX = 52
_WARM_TEXT = "啊"
_HELP = "type Chinese, Enter speaks · Tab image · F1 mask · F2 emotion · Esc quits"


def _pygame():
    os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
    try:
        import pygame
    except ImportError:
        raise ImageTalkError("the live player needs pygame; install it with: pip install 'imagetalk[live]'"
                             ) from None
    return pygame


@dataclass
class LiveStats:
    """What a run of the player did.

    Attributes
    ----------
    frames : int
        Frames drawn.
    seconds : float
        Time covered, on the player's clock.
    work_s : float
        Time spent making and showing frames (events, frame_at, blit, flip), without any waiting.
    max_frame_ms : float
        The slowest frame's work.
    speaking_frames, mouth_open_frames : int
        Frames inside an utterance's sound, and frames whose lips were apart.
    utterances : int
        Texts whose sound started.
    latencies_ms : list of float
        For each utterance, Enter to the start of its sound and motion.
    image_index : int
        The image shown at the end.
    overlay : bool
        Whether the mask overlay was on at the end.
    emotion : str or None
        The emotion held at the end.
    messages : list of str
        Problems shown in the window (a text that could not be spoken, an image without a face).
    """

    frames: int = 0
    seconds: float = 0.0
    work_s: float = 0.0
    max_frame_ms: float = 0.0
    speaking_frames: int = 0
    mouth_open_frames: int = 0
    utterances: int = 0
    latencies_ms: list[float] = field(default_factory=list)
    image_index: int = 0
    overlay: bool = False
    emotion: str | None = None
    messages: list[str] = field(default_factory=list)

    @property
    def render_fps(self) -> float:
        """Frames per second the loop could draw: frames over working time (sleeping not counted)."""
        return self.frames / self.work_s if self.work_s > 0 else 0.0

    @property
    def fps(self) -> float:
        """Frames per second actually drawn, over the clock time covered."""
        return self.frames / self.seconds if self.seconds > 0 else 0.0


@dataclass(eq=False)
class _Piece:
    """One piece of an utterance, ready to play: its sound, and its mouth keys in its own time."""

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


def _whole(text: str, voice: str, rate: float) -> Iterator[Speech]:
    """Speak in one go, or clause by clause if the pipeline offers it."""
    stream = getattr(pipeline, "speak_stream", None)
    if callable(stream):
        yield from stream(text, voice, rate)
    else:
        yield pipeline.speak(text, voice, rate)


class _Mixer:
    """Sound out through pygame.mixer, on one channel; pieces queue back to back."""

    def __init__(self, pygame) -> None:
        self._pygame = pygame
        pygame.mixer.init(frequency=_MIXER_RATE, size=-16, channels=2, buffer=_MIXER_BUFFER)
        self.rate, _size, self.channels = pygame.mixer.get_init()
        # Samples waiting in SDL's buffer have not been heard yet.
        self.latency_s = _MIXER_BUFFER / self.rate
        self._channel = pygame.mixer.Channel(0)

    def play(self, samples: np.ndarray, queued: bool) -> None:
        sound = self._pygame.mixer.Sound(buffer=samples.tobytes())
        if queued:
            self._channel.queue(sound)
        else:
            self._channel.play(sound)

    def close(self) -> None:
        self._channel.stop()
        self._pygame.mixer.quit()


class _Silent:
    """No sound device: the clock alone says where the (unheard) sound is."""

    rate = _MIXER_RATE
    channels = 1
    latency_s = 0.0

    def play(self, samples: np.ndarray, queued: bool) -> None:
        pass

    def close(self) -> None:
        pass


def to_samples(audio: np.ndarray, sample_rate: int, rate: int, channels: int) -> np.ndarray:
    """Float audio in [-1, 1] to interleaved int16 at the mixer's rate (linear resampling)."""
    audio = np.asarray(audio, np.float32)
    if sample_rate != rate and len(audio):
        n_out = max(1, round(len(audio) * rate / sample_rate))
        audio = np.interp(np.arange(n_out) * (sample_rate / rate), np.arange(len(audio)), audio)
    pcm = (np.clip(audio, -1.0, 1.0) * 32767).astype(np.int16)
    return np.ascontiguousarray(np.repeat(pcm[:, None], channels, axis=1))


class _Speaker:
    """Text to ready pieces, in a background thread (or at once, if not threaded)."""

    def __init__(self, voice: str, rate: float, settings: pipeline.Settings, seed: int,
                 stream: Callable[[str, str, float], Iterable[Speech]], out: _Mixer | _Silent,
                 threaded: bool, warm: bool) -> None:
        self.voice, self.rate, self.settings, self.seed = voice, rate, settings, seed
        self.stream, self.out, self.threaded = stream, out, threaded
        self.ready: queue.Queue[_Piece | ImageTalkError | int] = queue.Queue()
        self._requests: queue.Queue[tuple[int, str, float] | None] = queue.Queue()
        self._count = 0
        self._lock = threading.Lock()
        self.busy = 0
        self.warmed = threading.Event()
        self._thread = None
        if threaded:
            self._thread = threading.Thread(target=self._loop, args=(warm,), name="imagetalk-speaker", daemon=True)
            self._thread.start()
        elif warm:
            self._warm()
        if not (threaded and warm):
            self.warmed.set()

    def submit(self, text: str, entered_s: float) -> int:
        with self._lock:
            self._count += 1
            request = self._count
            self.busy += 1
        if self.threaded:
            self._requests.put((request, text, entered_s))
        else:
            self._make(request, text, entered_s)
        return request

    def close(self) -> None:
        if self._thread is not None:
            self._requests.put(None)

    def _warm(self) -> None:
        # Loading a voice (the neural models) takes a few tenths of a second: do it before the first Enter.
        try:
            pipeline.speak(_WARM_TEXT, self.voice, self.rate)
        except ImageTalkError as error:
            self.ready.put(error)
        finally:
            self.warmed.set()

    def _loop(self, warm: bool) -> None:
        if warm:
            self._warm()
        while (job := self._requests.get()) is not None:
            self._make(*job)

    def _make(self, request: int, text: str, entered_s: float) -> None:
        try:
            for index, speech in enumerate(self.stream(text, self.voice, self.rate)):
                lead = pipeline.lead_for(speech, self.settings, LEAD_S) if index == 0 else 0.0
                padded = pipeline.pad_speech(speech, lead, 0.0)
                timeline = pipeline.animate(padded, self.settings, self.seed)
                samples = to_samples(padded.audio, padded.sample_rate, self.out.rate, self.out.channels)
                self.ready.put(_Piece(request, index == 0, padded, timeline, samples, entered_s))
        except ImageTalkError as error:
            self.ready.put(error)
        finally:
            with self._lock:
                self.busy -= 1
            self.ready.put(request)


def find_cjk_font() -> str | None:
    """A font file with Chinese glyphs, from fontconfig (``fc-list :lang=zh``), or None."""
    if shutil.which("fc-list") is None:
        return None
    try:
        listing = subprocess.run(["fc-list", ":lang=zh", "file"], capture_output=True, text=True, timeout=5,
                                 check=False).stdout
    except (OSError, subprocess.SubprocessError):
        return None
    paths = sorted({line.split(":")[0].strip() for line in listing.splitlines() if line.strip()})
    paths = [path for path in paths if Path(path).suffix.lower() in (".ttf", ".otf", ".ttc") and Path(path).exists()]
    # Prefer a sans face (Noto Sans CJK, WenQuanYi) for a prompt line.
    paths.sort(key=lambda path: ("sans" not in path.lower() and "wqy" not in path.lower(), path))
    return paths[0] if paths else None


_KEY_NAMES = ("return", "backspace", "tab", "f1", "f2", "m", "escape", "v")


class LivePlayer:
    """A window showing one face, idle but alive, that speaks typed text with sound.

    Parameters
    ----------
    image_paths : sequence of str
        Pictures to cycle through with Tab; the first is fitted at once (errors raise), the
        others when first shown.
    settings : Settings
        Voice, rate, timing, life and ease, as for ``say``; ``settings.emotions[0]`` is held at start.
        ``settings.fps`` is not used (the window runs at ``fps``).
    voice : str, optional
        Overrides ``settings.voice``.
    seed : int
        Blinks, head motion and perturbation pattern.
    fps : int
        Frames per second the loop aims at.
    size : int
        Long side of the face in pixels, when ``settings.size`` is not set.
    headless : bool
        Use SDL's dummy video and audio drivers (no window, no sound) and do not wait between frames.
    clock : callable, optional
        Seconds, monotonic; :func:`time.perf_counter` by default. Tests inject a fake one.
    threaded : bool
        Make speech in a background thread (otherwise :meth:`say` returns when it is ready).
    audio : bool
        Play sound through pygame.mixer; without it (or without a sound device) the clock alone runs the mouth.
    stdin : bool
        Also speak lines typed in the terminal.
    measure : bool
        Count frames whose lips are apart (one extra ``pose_at`` per frame).
    stream : callable, optional
        ``stream(text, voice, rate)`` yielding Speech pieces that play back to back; by default
        ``pipeline.speak_stream`` if the pipeline has it, else ``pipeline.speak`` in one piece.
    warm : bool
        Load the voice before the first text is typed.
    """

    def __init__(self, image_paths: Sequence[str], settings: pipeline.Settings = pipeline.Settings(),
                 voice: str | None = None, *, seed: int = 0, fps: int = 60, size: int = 512, headless: bool = False,
                 clock: Callable[[], float] | None = None, threaded: bool = True, audio: bool = True,
                 stdin: bool = False, measure: bool | None = None,
                 stream: Callable[[str, str, float], Iterable[Speech]] | None = None, warm: bool = True) -> None:
        if not image_paths:
            raise ImageTalkError("no image given; name at least one face picture")
        if headless:
            os.environ["SDL_VIDEODRIVER"] = os.environ.get("SDL_VIDEODRIVER") if os.environ.get(
                "SDL_VIDEODRIVER") in ("dummy", "offscreen") else "dummy"
            os.environ["SDL_AUDIODRIVER"] = os.environ.get("SDL_AUDIODRIVER") if os.environ.get(
                "SDL_AUDIODRIVER") in ("dummy", "disk") else "dummy"
        self._pg = _pygame()
        self.paths = list(image_paths)
        self.voice = voice or settings.voice
        self.settings = dataclasses.replace(settings, voice=self.voice, size=settings.size or size, emotions=())
        self.seed = seed
        self.fps = fps
        self.headless = headless
        self.pace = not headless
        self.measure = headless if measure is None else measure
        self._clock = clock or time.perf_counter
        self._faces: list[pipeline.Face | None] = [None] * len(self.paths)
        self._index = 0
        self._face = self._fit(0)  # raises: the CLI reports a bad first image with its exit code
        self._stats = LiveStats()
        self._running = True
        self.overlay = False
        self.typed = ""
        self._composing = ""
        self._swallow: str | None = None
        self._message = ""
        self._emotion_cycle: tuple[str | None, ...] = (None, *pipeline.EMOTIONS)
        held = settings.emotions[0] if settings.emotions else None
        self._emotion: str | None = held[0] if held else None
        self._emotion_strength = held[1] if held else _EMOTION_STRENGTH
        self._emotions: list[EmotionSegment] = (
            [EmotionSegment(-1.0, math.inf, held[0], held[1])] if held else [])
        self._segments: list[_Piece] = []
        self._pending: collections.deque[_Piece] = collections.deque()
        self._idle = pipeline.idle_timeline(_IDLE_CHUNK_S, self.settings, seed)
        self._dirty = True
        self._timeline: Timeline | None = None
        self._view: pipeline.FaceView | None = None
        self._neutral_gap = 0.0
        self._bar_key: tuple | None = None
        self._bar = None
        self._screen = None
        self._size: tuple[int, int] | None = None

        pg = self._pg
        pg.display.init()
        pg.font.init()
        self._out: _Mixer | _Silent = _Silent()
        if audio:
            try:
                self._out = _Mixer(pg)
            except pg.error as error:
                self._note(f"no sound ({error}); the face speaks silently")
        self._warm_renderer()
        self._start = self._clock()
        self._rebuild(self._now())
        font_path = find_cjk_font()
        self.cjk = font_path is not None
        self._font = pg.font.Font(font_path, 22)
        self._small = pg.font.Font(font_path, 15)
        self._pinyin_cache: dict[str, str] = {}
        self._pinyin_job: threading.Thread | None = None
        with contextlib.suppress(pg.error):
            pg.key.start_text_input()
        self._scrap = False
        try:
            pg.scrap.init()
            self._scrap = True
        except (pg.error, AttributeError, NotImplementedError):
            pass
        self._speaker = _Speaker(self.voice, self.settings.rate, self.settings, seed, stream or _whole, self._out,
                                 threaded, warm)
        if stdin:
            threading.Thread(target=self._read_stdin, name="imagetalk-stdin", daemon=True).start()

    # ------------------------------------------------------------------ actions

    def say(self, text: str) -> None:
        """Speak ``text`` after whatever is being said (Enter in the window does this)."""
        text = text.strip()
        if text:
            self._speaker.submit(text, time.perf_counter())

    def next_image(self) -> None:
        """Show the next picture (Tab), fitting its mask the first time; pictures without a face are skipped."""
        for step in range(1, len(self.paths) + 1):
            index = (self._index + step) % len(self.paths)
            try:
                face = self._fit(index)
            except ImageTalkError as error:
                self._note(str(error))
                continue
            self._index, self._face, self._dirty = index, face, True
            return

    def toggle_overlay(self) -> None:
        """Draw the fitted Talk Mask over the face, or stop drawing it (F1, or M with an empty prompt)."""
        self.overlay = not self.overlay

    def next_emotion(self) -> str | None:
        """Fade to the next emotion: none, then each of EMOTIONS in turn (F2)."""
        now = self._now()
        position = self._emotion_cycle.index(self._emotion) if self._emotion in self._emotion_cycle else 0
        self._emotion = self._emotion_cycle[(position + 1) % len(self._emotion_cycle)]
        # The held one fades out while the next fades in.
        self._emotions = [dataclasses.replace(seg, end_s=min(seg.end_s, now + _EMOTION_FADE_S))
                          for seg in self._emotions if seg.end_s > now]
        if self._emotion is not None:
            self._emotions.append(EmotionSegment(now, math.inf, self._emotion, self._emotion_strength))
        self._dirty = True
        return self._emotion

    def paste(self, text: str | None = None) -> None:
        """Add the clipboard's text (or ``text``) to the prompt (Ctrl+V)."""
        if text is None:
            text = self._clipboard()
        if text:
            self.typed += text.replace("\r\n", "\n").replace("\r", "\n")

    def quit(self) -> None:
        self._running = False

    # ------------------------------------------------------------------ scripted events

    def post_key(self, name: str, ctrl: bool = False) -> None:
        """Post a key press as pygame would: ``return``, ``backspace``, ``tab``, ``f1``, ``f2``, ``m``, ``escape``."""
        pg = self._pg
        key = getattr(pg, f"K_{name}" if len(name) == 1 else f"K_{name.upper()}")
        mod = pg.KMOD_CTRL if ctrl else pg.KMOD_NONE
        pg.event.post(pg.event.Event(pg.KEYDOWN, key=key, mod=mod, unicode="", scancode=0))

    def post_text(self, text: str) -> None:
        """Post typed (or IME-committed) text as a pygame TEXTINPUT event."""
        pg = self._pg
        pg.event.post(pg.event.Event(pg.TEXTINPUT, text=text))

    # ------------------------------------------------------------------ the loop

    def run(self, script: Sequence[tuple[float, object]] = (), max_frames: int | None = None,
            max_seconds: float | None = None) -> LiveStats:
        """Draw frames until Esc, the window is closed, or a limit is reached.

        ``script`` is a list of ``(seconds, action)`` done when the clock reaches them: ``("say", text)``,
        ``("type", text)``, ``("key", name)``, ``("paste", text)``, or a callable taking the player.
        """
        todo = sorted(script, key=lambda entry: entry[0])
        started = self._clock()
        period = 1.0 / self.fps
        deadline = time.perf_counter()
        while self._running:
            elapsed = self._clock() - started
            while todo and todo[0][0] <= elapsed:
                self._perform(todo.pop(0)[1])
            self.step()
            if max_frames is not None and self._stats.frames >= max_frames:
                break
            if max_seconds is not None and self._clock() - started >= max_seconds:
                break
            if self.pace:
                # While speech is being made and nothing plays, the idle face draws at half rate: the
                # voice gets the CPU, and the first sound comes sooner.
                making = self._speaker.busy and self.audio_position() is None
                step = period * (2 if making else 1)
                deadline = max(deadline + step, time.perf_counter() - step)
                time.sleep(max(0.0, deadline - time.perf_counter()))
        return self.stats()

    def step(self) -> float:
        """Handle events and draw one frame; return the time it shows (seconds on the player's clock)."""
        began = time.perf_counter()
        self._events()
        now = self._now()
        self._receive()
        self._schedule(now)
        if now > self._idle.duration_s - _IDLE_MARGIN_S:
            self._idle = pipeline.idle_timeline(self._idle.duration_s + _IDLE_CHUNK_S, self.settings, self.seed)
            self._dirty = True
        if self._dirty:
            self._rebuild(now)
        vertices = self._view.pose(self._timeline, now)
        frame = self._view.render(vertices)
        speaking = any(seg.start_s <= now < seg.end_s for seg in self._segments)
        self._show(self._draw_overlay(frame, vertices) if self.overlay else self._surface(frame), speaking)
        stats = self._stats
        work = time.perf_counter() - began
        stats.frames += 1
        stats.work_s += work
        stats.max_frame_ms = max(stats.max_frame_ms, work * 1000)
        stats.seconds = now
        stats.speaking_frames += speaking
        if self.measure and self._view.lip_gap_px(vertices) > self._neutral_gap + 1.0:
            stats.mouth_open_frames += 1
        return now

    def stats(self) -> LiveStats:
        self._stats.image_index, self._stats.overlay, self._stats.emotion = self._index, self.overlay, self._emotion
        return dataclasses.replace(self._stats, latencies_ms=list(self._stats.latencies_ms),
                                   messages=list(self._stats.messages))

    def wait_warm(self, timeout: float | None = None) -> bool:
        """Wait until the voice is loaded (it loads in the background at start); True if it is."""
        return self._speaker.warmed.wait(timeout)

    def audio_position(self) -> float | None:
        """Seconds into the sound of the utterance playing now, or None when silent."""
        now = self._now()
        for seg in self._segments:
            if seg.start_s <= now < seg.end_s:
                return now - seg.start_s
        return None

    @property
    def speaking(self) -> bool:
        """Whether speech is being made, waiting, or playing."""
        return bool(self._speaker.busy or self._pending or not self._speaker.ready.empty()
                    or any(seg.end_s > self._now() for seg in self._segments))

    @property
    def frame_size(self) -> tuple[int, int]:
        """(width, height) of the face in the window."""
        return self._size

    @property
    def surface(self):
        """The window's pygame surface: the face on top, the prompt bar below."""
        return self._screen

    def close(self) -> None:
        self._running = False
        self._speaker.close()
        self._out.close()
        with contextlib.suppress(self._pg.error):
            self._pg.key.stop_text_input()
        self._pg.display.quit()

    def __enter__(self) -> LivePlayer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ------------------------------------------------------------------ inside

    def _now(self) -> float:
        return self._clock() - self._start

    def _note(self, message: str) -> None:
        self._message = message
        self._stats.messages.append(message)
        print(f"imagetalk: {message}", file=sys.stderr)

    def _fit(self, index: int) -> pipeline.Face:
        face = self._faces[index]
        if face is None:
            pixels, name = pipeline.read_face(self.paths[index])
            face = self._faces[index] = pipeline.fit_face(pixels, name)
        return face

    def _perform(self, action: object) -> None:
        if callable(action):
            action(self)
            return
        kind, value = action  # type: ignore[misc]
        if kind == "say":
            self.say(value)
        elif kind == "type":
            self.post_text(value)
        elif kind == "key":
            self.post_key(value)
        elif kind == "paste":
            self.paste(value)
        else:
            raise ValueError(f"unknown scripted action {kind!r}")

    def _events(self) -> None:
        pg = self._pg
        for event in pg.event.get():
            if event.type == pg.QUIT:
                self._running = False
            elif event.type == pg.KEYDOWN:
                self._key(event.key, getattr(event, "mod", 0))
            elif event.type == pg.TEXTINPUT:
                if self._swallow is not None and event.text.lower() == self._swallow:
                    self._swallow = None
                    continue
                self._swallow = None
                self.typed += event.text
                self._composing = ""
            elif event.type == pg.TEXTEDITING:
                self._composing = event.text

    def _key(self, key: int, mod: int) -> None:
        pg = self._pg
        self._swallow = None
        if key == pg.K_ESCAPE:
            self._running = False
        elif key in (pg.K_RETURN, pg.K_KP_ENTER):
            if not self._composing:
                text, self.typed = self.typed, ""
                self._message = ""
                self.say(text)
        elif key == pg.K_BACKSPACE:
            if not self._composing:
                self.typed = self.typed[:-1]
        elif key == pg.K_TAB:
            self.next_image()
        elif key == pg.K_F1:
            self.toggle_overlay()
        elif key == pg.K_F2:
            self.next_emotion()
        elif (key == pg.K_v and mod & pg.KMOD_CTRL) or (key == pg.K_INSERT and mod & pg.KMOD_SHIFT):
            self.paste()
        elif key == pg.K_m and not self.typed and not self._composing and not mod & (pg.KMOD_CTRL | pg.KMOD_ALT):
            self.toggle_overlay()
            self._swallow = "m"  # the same key press also arrives as TEXTINPUT "m"

    def _clipboard(self) -> str:
        pg = self._pg
        if not self._scrap:
            return ""
        try:
            if hasattr(pg.scrap, "get_text"):
                return pg.scrap.get_text() or ""
            raw = pg.scrap.get(pg.SCRAP_TEXT)
            return raw.decode("utf-8", "replace").rstrip("\x00") if raw else ""
        except (pg.error, UnicodeError):
            return ""

    def _read_stdin(self) -> None:
        try:
            for line in sys.stdin:
                self.say(line)
        except (OSError, ValueError, UnicodeDecodeError):
            pass

    def _receive(self) -> None:
        while True:
            try:
                item = self._speaker.ready.get_nowait()
            except queue.Empty:
                return
            if isinstance(item, _Piece):
                self._pending.append(item)
            elif isinstance(item, ImageTalkError):
                self._note(str(item))

    def _schedule(self, now: float) -> None:
        """Start (or queue behind the sound playing) each piece that is ready."""
        while self._pending:
            piece = self._pending[0]
            last = self._segments[-1] if self._segments else None
            if last is not None and last.end_s > now:
                if last.start_s > now:  # the channel's one queue slot is taken
                    return
                piece.start_s = last.end_s
                self._out.play(piece.samples, queued=True)
            else:
                self._out.play(piece.samples, queued=False)
                piece.start_s = now + self._out.latency_s
            if piece.first:
                self._stats.utterances += 1
                self._stats.latencies_ms.append((time.perf_counter() - piece.entered_s) * 1000)
            self._segments.append(piece)
            self._pending.popleft()
            self._dirty = True

    def _compose(self, now: float) -> Timeline:
        """The one timeline on the global clock: idle life, the utterances' mouths, the emotions."""
        self._segments = [seg for seg in self._segments if seg.end_s + _KEEP_S > now]
        self._emotions = [seg for seg in self._emotions if seg.end_s > now - _KEEP_S]
        rest = Timeline(0.0, (MouthKey(0.0, "rest"),))
        mouth = pipeline.concat([rest, *(pipeline.shift(seg.timeline, seg.start_s) for seg in self._segments)])
        idle = dataclasses.replace(pipeline.since(self._idle, now - _KEEP_S), emotions=tuple(self._emotions))
        return pipeline.with_mouth(idle, mouth)

    def _warm_renderer(self) -> None:
        """Draw an open mouth and closed eyes once, so the renderer's compiled parts are ready before speech."""
        sample = Timeline(1.0, (MouthKey(0.0, "open"),), blinks_s=(0.0,))
        pipeline.FaceView.of(self._face, self.settings.size).frame(sample, 0.08)

    def _rebuild(self, now: float) -> None:
        self._timeline = self._compose(now)
        if self._view is None or self._view.face is not self._face:
            # Only a new face (or mask) makes a new view: a new utterance is only a new timeline.
            self._view = pipeline.FaceView.of(self._face, self.settings.size)
            self._neutral_gap = self._view.lip_gap_px(self._face.mask.vertices_px)
            self._size = None
        self._dirty = False
        if self._size is None:
            width, height = self._view.size_px
            self._size = (width, height)
            self._screen = self._pg.display.set_mode((width, height + _BAR_PX))
            self._pg.display.set_caption(f"Image Talk — {Path(self.paths[self._index]).name}")
            self._bar_key = None

    def _surface(self, frame: np.ndarray):
        frame = np.ascontiguousarray(frame)
        return self._pg.image.frombuffer(frame, (frame.shape[1], frame.shape[0]), "RGB")

    def _draw_overlay(self, frame: np.ndarray, vertices: np.ndarray):
        return self._surface(pipeline.draw_mask_overlay(frame, vertices, self._view))

    def _show(self, picture, speaking: bool) -> None:
        pg = self._pg
        width, height = picture.get_size()
        if (width, height) != self._size:  # another size from the renderer: a new window
            self._size = None
            self._rebuild(self._now())
        self._screen.blit(picture, (0, 0))
        self._screen.blit(self._prompt_bar(speaking), (0, height))
        pg.display.flip()

    def _prompt_bar(self, speaking: bool):
        state = "speaking" if speaking else ("thinking" if self._speaker.busy or self._pending else "")
        key = (self.typed, self._composing, self._message, self._emotion, state, self._index, self._size)
        if key == self._bar_key:
            return self._bar
        pg = self._pg
        # The window manager's font usually has Chinese glyphs even when no font file is found here.
        pg.display.set_caption(f"Image Talk — {Path(self.paths[self._index]).name}"
                               + (f" — {self.typed}{self._composing}" if self.typed or self._composing else ""))
        bar = pg.Surface((self._size[0], _BAR_PX))
        bar.fill((24, 26, 30))
        line = self._shown(self.typed) + (f"[{self._shown(self._composing)}]" if self._composing else "")
        bar.blit(self._fit_text(self._font, "> " + line + "▏" if line else "> ", (235, 235, 235)), (6, 4))
        status = " · ".join(part for part in (Path(self.paths[self._index]).name, self._emotion or "neutral",
                                              self.voice, state) if part)
        bar.blit(self._fit_text(self._small, self._message or (status + " — " + _HELP), (150, 160, 170)),
                 (6, _BAR_PX - 20))
        self._bar_key, self._bar = key, bar
        return bar

    def _fit_text(self, font, text: str, colour: tuple[int, int, int]):
        limit = self._size[0] - 12
        surface = font.render(text, True, colour)
        while surface.get_width() > limit and len(text) > 4:
            text = "…" + text[len(text) // 4 + 1:]  # show the end, where the typing is
            surface = font.render(text, True, colour)
        return surface

    def _shown(self, text: str) -> str:
        """How typed text is shown: itself with a CJK font, else its pinyin (or a count of characters)."""
        text = text.replace("\n", " ")
        if self.cjk or all(ord(char) < 0x2E80 for char in text):
            return text
        shown = self._pinyin_cache.get(text)
        if shown is None:
            # The text front end takes a while to load the first time: read it out of the loop.
            shown = f"(typing… {len(text)} characters)"
            if self._pinyin_job is None or not self._pinyin_job.is_alive():
                self._pinyin_job = threading.Thread(target=self._pinyin, args=(text,), daemon=True)
                self._pinyin_job.start()
        return shown

    def _pinyin(self, text: str) -> None:
        try:
            shown = " ".join(str(item.get("spoken", item["text"])) for item in pipeline.items_json(text))
        except (ImageTalkError, KeyError):
            shown = f"(typing… {len(text)} characters)"
        self._pinyin_cache[text] = shown
        self._bar_key = None  # draw the prompt again


def split_inputs(inputs: Sequence[str]) -> tuple[list[str], str | None]:
    """``IMAGE [IMAGE...] [TEXT]`` to images and text: the last argument is TEXT unless it names a file."""
    inputs = list(inputs)
    if len(inputs) > 1 and not Path(inputs[-1]).exists():
        return inputs[:-1], inputs[-1]
    return inputs, None


def play(image_paths: Sequence[str], text: str | None = None, settings: pipeline.Settings = pipeline.Settings(),
         voice: str | None = None, *, seed: int = 0, fps: int = 60, size: int = 512, stdin: bool = True,
         headless: bool = False, max_seconds: float | None = None) -> int:
    """Open the live window (``imagetalk play``); return the exit code.

    ``text``, if given, is spoken once the window is up. Lines typed in the
    terminal are spoken too when ``stdin`` is set. Raises ImageTalkError (with
    its exit code) if the first image cannot be read or has no face, or if
    pygame or a display is missing.
    """
    pg = _pygame()
    try:
        player = LivePlayer(image_paths, settings, voice, seed=seed, fps=fps, size=size, headless=headless,
                            stdin=stdin and sys.stdin is not None)
    except pg.error as error:
        raise ImageTalkError(f"cannot open a window ({error}); run it in a desktop session, or set "
                             "SDL_VIDEODRIVER=dummy to run without one") from None
    with player:
        if text:
            player.say(text)
        if stdin:
            print("imagetalk: type Chinese text in the window or here and press Enter; Esc in the window quits",
                  file=sys.stderr)
        stats = player.run(max_seconds=max_seconds)
    print(f"imagetalk: {stats.frames} frames at {stats.fps:.0f} fps (could draw {stats.render_fps:.0f}), "
          f"{stats.utterances} utterances", file=sys.stderr)
    return 0
