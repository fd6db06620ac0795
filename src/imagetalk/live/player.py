"""The live window: one still face, idle but alive, that speaks what is typed, with sound.

The player ties four parts together and has no logic of its own beyond the frame loop:

* :mod:`~imagetalk.live.clock` — the clock (the player's timeline, which is also where the sound is
  heard) and the sound output;
* :mod:`~imagetalk.live.schedule` — speech pieces placed on the clock, emotions, idle life, and the
  one composite timeline (pure, no pygame);
* :mod:`~imagetalk.live.speaker` — speech made in a background thread;
* :mod:`~imagetalk.live.window` — the pygame window, the prompt bar and the key table.

Each frame: the window's events do their actions; ``now = clock.next_frame()``; the pieces that are
ready are placed and their sound handed to the output; the face is ``view.pose(schedule.timeline(now),
now)``, posed and drawn by one :class:`~imagetalk.pipeline.FaceView` per picture. If a frame is dropped, the
next one is made for the current time, so lips and sound stay locked.

Keys: Enter speaks the prompt, Tab switches image, F1 (or M when the prompt is empty) toggles the mask
overlay, F2 cycles emotions, F3 switches between the framing (``--frame``, the video's crop) and the whole image
(or, for a picture shown whole, a bust), Ctrl+V pastes, Esc quits. Lines typed in the terminal are spoken too.
``/audio PATH [TEXT]`` typed speaks a recording (docs/live.md).
"""

from __future__ import annotations

import dataclasses
import queue
import shlex
import sys
import threading
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from imagetalk import pipeline
from imagetalk.errors import ImageTalkError
from imagetalk.live.clock import Clock, Mixer, Silent
from imagetalk.live.schedule import Piece, Schedule
from imagetalk.live.speaker import LEAD_S, Speaker, whole
from imagetalk.live.voices import voice_command
from imagetalk.live.window import Window, find_cjk_font, load_pygame
from imagetalk.types import MouthKey, Speech, Timeline

__all__ = ["LivePlayer", "LiveStats", "play", "split_inputs", "audio_command", "find_cjk_font", "LEAD_S"]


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
        Time spent making and showing frames (events, pose, render, blit, flip), without any waiting.
    max_frame_ms : float
        The slowest frame's work.
    speaking_frames, mouth_open_frames : int
        Frames inside an utterance's sound, and frames whose lips were apart.
    utterances : int
        Texts whose sound started.
    latencies_ms : list of float
        For each utterance, Enter to the start of its sound and motion.
    changes_ms : list of float
        For each frame in which pieces of speech started, the time spent placing them and composing the
        new timeline (the change of utterance; handing the sound to the output not counted).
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
    changes_ms: list[float] = field(default_factory=list)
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
    clock : Clock or callable, optional
        A :class:`~imagetalk.live.clock.Clock`, used as it is; or a source of monotonic seconds
        (:func:`time.perf_counter` by default; tests inject a fake one) for a clock with the sound
        output's latency.
    threaded : bool
        Make speech in a background thread (otherwise :meth:`say` returns when it is ready).
    audio : bool
        Play sound through pygame.mixer; without it (or without a sound device) the clock alone runs the mouth.
    stdin : bool
        Also speak lines typed in the terminal.
    measure : bool
        Count frames whose lips are apart (headless by default).
    stream : callable, optional
        ``stream(text, voice, rate)`` yielding Speech pieces that play back to back; by default
        ``pipeline.speak_stream`` if the pipeline has it, else ``pipeline.speak`` in one piece.
    warm : bool
        Load the voice before the first text is typed.
    """

    def __init__(self, image_paths: Sequence[str], settings: pipeline.Settings = pipeline.Settings(),
                 voice: str | None = None, *, seed: int = 0, fps: int = pipeline.LIVE_FPS,
                 size: int = pipeline.LIVE_SIZE_PX, headless: bool = False,
                 clock: Clock | Callable[[], float] | None = None, threaded: bool = True, audio: bool = True,
                 stdin: bool = False, measure: bool | None = None,
                 stream: Callable[[str, str, float], Iterable[Speech]] | None = None, warm: bool = True) -> None:
        if not image_paths:
            raise ImageTalkError("no image given; name at least one face picture")
        self._pg = pg = load_pygame(headless)
        self.paths = list(image_paths)
        self.voice = voice or settings.voice
        held = settings.emotions[0] if settings.emotions else None
        self.settings = dataclasses.replace(settings, voice=self.voice, size=settings.size or size, emotions=())
        self.seed, self.fps, self.headless, self.pace = seed, fps, headless, not headless
        self.measure = headless if measure is None else measure
        self.overlay = False
        self.switched = False  # F3: the other framing
        self._running = True
        self._stats = LiveStats()
        self._faces: list[pipeline.Face | None] = [None] * len(self.paths)
        self._index = 0
        self._show_face(self._fit(0))  # raises: the CLI reports a bad first image with its exit code
        self.schedule = Schedule(self.settings, seed, held)
        self.window = Window(pg, self.view.size_px, self._title(), {
            "quit": self.quit, "next_image": self.next_image, "toggle_overlay": self.toggle_overlay,
            "next_emotion": self.next_emotion, "toggle_frame": self.toggle_frame}, self.say)
        self._out: Mixer | Silent = Silent()
        if audio:
            try:
                self._out = Mixer(pg)
            except pg.error as error:
                self._note(f"no sound ({error}); the face speaks silently")
        self._warm_renderer()
        self.clock = clock if isinstance(clock, Clock) else Clock(clock, self._out.latency_s)
        self.clock.start()
        self._speaker = Speaker(self.settings, seed, stream or whole, self._out.rate, self._out.channels,
                                threaded, warm)
        if stdin:
            threading.Thread(target=self._read_stdin, name="imagetalk-stdin", daemon=True).start()

    # ------------------------------------------------------------------ actions

    def say(self, text: str) -> None:
        """Speak ``text`` after whatever is being said (Enter in the window does this).

        ``/audio PATH [TEXT]`` speaks the recording at PATH instead, TEXT its transcript (:meth:`say_recording`);
        ``/voices`` lists the voices and ``/voice NAME`` switches to one (:mod:`imagetalk.live.voices`).
        """
        text = text.strip()
        command = audio_command(text)
        if (shown := voice_command(text, self.use_voice, self.say)) is not None:
            self._note(shown)
        elif command is not None:
            if isinstance(command, str):
                self._note(command)
            else:
                self.say_recording(*command)
        elif text:
            self._speaker.submit(text, time.perf_counter())

    def say_recording(self, path: str, text: str | None = None) -> None:
        """Speak the recording at ``path`` after whatever is being said, with its own sound: each syllable of
        ``text`` aligned in it, or, without ``text``, of the words recognised (shown as ``heard: ...``).
        A recording that cannot be used is one line in the window, as a text that cannot be spoken."""
        self._speaker.submit_recording(path, text, time.perf_counter())

    def use_voice(self, name: str) -> None:
        """Speak what is typed from now on with voice ``name``; a :class:`SettingsError` if it is unknown."""
        self.settings = self._speaker.settings = dataclasses.replace(self.settings, voice=name)
        self.voice = name

    def next_image(self) -> None:
        """Show the next picture (Tab), fitting its mask the first time; pictures without a face are skipped."""
        for step in range(1, len(self.paths) + 1):
            index = (self._index + step) % len(self.paths)
            try:
                face = self._fit(index)
            except ImageTalkError as error:
                self._note(str(error))
                continue
            self._index = index
            self._show_face(face)
            return

    def toggle_overlay(self) -> None:
        """Draw the fitted Talk Mask over the face, or stop drawing it (F1, or M with an empty prompt)."""
        self.overlay = not self.overlay

    def next_emotion(self) -> str | None:
        """Fade to the next emotion: none, then each of EMOTIONS in turn (F2)."""
        return self.schedule.next_emotion(self.clock.time)

    def toggle_frame(self) -> str:
        """Switch between the framing and the whole image (F3); returns the framing now shown."""
        self.switched = not self.switched
        self._show_face(self.face)
        framing = self.framing
        self.window.message = f"frame: {framing}"
        return framing

    @property
    def framing(self) -> str:
        """How the face is framed now: ``--frame`` (or the default rule), or after F3 the other one."""
        chosen = self.settings.frame or pipeline.default_framing(self.face)
        if not self.switched:
            return chosen
        return "bust" if chosen == "full" else "full"

    def paste(self, text: str | None = None) -> None:
        """Add the clipboard's text (or ``text``) to the prompt (Ctrl+V)."""
        self.window.paste(text)

    def quit(self) -> None:
        self._running = False

    def post_key(self, name: str, ctrl: bool = False) -> None:
        """Post a key press as pygame would: ``return``, ``backspace``, ``tab``, ``f1`` to ``f3``, ``m``, ``escape``."""
        self.window.post_key(name, ctrl)

    def post_text(self, text: str) -> None:
        """Post typed (or IME-committed) text as a pygame TEXTINPUT event."""
        self.window.post_text(text)

    # ------------------------------------------------------------------ the loop

    def run(self, script: Sequence[tuple[float, object]] = (), max_frames: int | None = None,
            max_seconds: float | None = None) -> LiveStats:
        """Draw frames until Esc, the window is closed, or a limit is reached.

        ``script`` is a list of ``(seconds, action)`` done when the clock reaches them: ``("say", text)``,
        ``("type", text)``, ``("key", name)``, ``("paste", text)``, or a callable taking the player.
        """
        todo = sorted(script, key=lambda entry: entry[0])
        started = self.clock.time
        period = 1.0 / self.fps
        deadline = time.perf_counter()
        while self._running:
            while todo and todo[0][0] <= self.clock.time - started:
                self._perform(todo.pop(0)[1])
            self.step()
            if max_frames is not None and self._stats.frames >= max_frames:
                break
            if max_seconds is not None and self.clock.time - started >= max_seconds:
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
        self.window.handle_events()
        now, _frame_s = self.clock.next_frame()
        self._receive()
        timeline = self._advance(now)
        view = self.view
        vertices = view.pose(timeline, now)
        frame = view.render(vertices, view.tongue(timeline, now), view.gaze(timeline, now), view.depth(timeline, now))
        if self.overlay:
            frame = pipeline.draw_mask_overlay(frame, vertices, view)
        heard = self.schedule.sounding(now) is not None
        making = self._speaker.busy or self.schedule.pending
        state = "speaking" if heard else ("thinking" if making else "")
        self.window.show(frame, self._title(), (self.schedule.emotion or "neutral", self.voice, state))
        stats = self._stats
        work = time.perf_counter() - began
        stats.frames += 1
        stats.work_s += work
        stats.max_frame_ms = max(stats.max_frame_ms, work * 1000)
        stats.seconds = now
        stats.speaking_frames += heard
        if self.measure and view.lip_gap_px(vertices) > self._neutral_gap + 1.0:
            stats.mouth_open_frames += 1
        return now

    def stats(self) -> LiveStats:
        """What the player did so far (a copy)."""
        stats = self._stats
        stats.image_index, stats.overlay, stats.emotion = self._index, self.overlay, self.schedule.emotion
        return dataclasses.replace(stats, latencies_ms=list(stats.latencies_ms), changes_ms=list(stats.changes_ms),
                                   messages=list(stats.messages))

    def wait_warm(self, timeout: float | None = None) -> bool:
        """Wait until the voice is loaded (it loads in the background at start); True if it is."""
        return self._speaker.warmed.wait(timeout)

    def audio_position(self) -> float | None:
        """Seconds into the sound of the piece heard now, or None when silent."""
        now = self.clock.time
        piece = self.schedule.sounding(now)
        return None if piece is None else now - piece.start_s

    @property
    def speaking(self) -> bool:
        """Whether speech is being made, waiting, or playing."""
        return bool(self._speaker.busy or not self._speaker.ready.empty() or self.schedule.busy(self.clock.time))

    @property
    def typed(self) -> str:
        """The prompt's text."""
        return self.window.typed

    @property
    def frame_size(self) -> tuple[int, int]:
        """(width, height) of the face in the window."""
        return self.window.size

    @property
    def surface(self):
        """The window's pygame surface: the face on top, the prompt bar below."""
        return self.window.screen

    def close(self) -> None:
        self._running = False
        self._speaker.close()
        self._out.close()
        self.window.close()

    def __enter__(self) -> LivePlayer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ------------------------------------------------------------------ inside

    def _advance(self, now: float) -> Timeline:
        """Place the pieces that can start (handing their sound to the output) and return the timeline."""
        began = time.perf_counter()
        started = self.schedule.place(now, self.clock.latency_s)
        placed = time.perf_counter()
        for piece, queued in started:
            self._out.play(piece.samples, queued)
            if piece.first:
                self._stats.utterances += 1
                self._stats.latencies_ms.append((time.perf_counter() - piece.entered_s) * 1000)
        composing = time.perf_counter()
        timeline = self.schedule.timeline(now)
        if started:
            self._stats.changes_ms.append((placed - began + time.perf_counter() - composing) * 1000)
        return timeline

    def _receive(self) -> None:
        while True:
            try:
                item = self._speaker.ready.get_nowait()
            except queue.Empty:
                return
            if isinstance(item, Piece):
                self.schedule.add(item)
            elif isinstance(item, ImageTalkError | str):  # an error, or a note (the words heard)
                self._note(" ".join(str(item).split()))

    def _show_face(self, face: pipeline.Face) -> None:
        # Only a new face makes a new view: a new utterance is only a new timeline.
        self.face = face
        self.view = pipeline.FaceView.of(face, self.settings.size, crop_px=pipeline.frame_box(face, self.framing))
        self._neutral_gap = self.view.lip_gap_px(face.mask.vertices_px)

    def _warm_renderer(self) -> None:
        """Draw an open mouth and closed eyes once, so the renderer's compiled parts are ready before speech."""
        self.view.frame(Timeline(1.0, (MouthKey(0.0, "open"),), blinks_s=(0.0,)), 0.08)

    def _title(self) -> str:
        return Path(self.paths[self._index]).name

    def _note(self, message: str) -> None:
        self.window.message = message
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
        scripted = {"say": self.say, "type": self.post_text, "key": self.post_key, "paste": self.paste}
        if kind not in scripted:
            raise ValueError(f"unknown scripted action {kind!r}")
        scripted[kind](value)

    def _read_stdin(self) -> None:
        try:
            for line in sys.stdin:
                self.say(line)
        except (OSError, ValueError, UnicodeDecodeError):
            pass


def audio_command(line: str) -> tuple[str, str | None] | str | None:
    """``/audio PATH [TEXT]`` typed in the prompt as ``(PATH, TEXT or None)``; a message for one without a path or
    with unbalanced quotes; None for any other line. A path with spaces is quoted."""
    if line != "/audio" and not line.startswith("/audio "):
        return None
    try:
        words = shlex.split(line[len("/audio"):])
    except ValueError as error:
        return f"/audio: {error}; quote a path with spaces: /audio \"my talk.wav\" TEXT"
    if not words:
        return "/audio needs a recording: /audio PATH, or /audio PATH TEXT with its transcript"
    return words[0], " ".join(words[1:]) or None


def split_inputs(inputs: Sequence[str]) -> tuple[list[str], str | None]:
    """``IMAGE [IMAGE...] [TEXT]`` to images and text: the last argument is TEXT unless it names a file."""
    inputs = list(inputs)
    if len(inputs) > 1 and not Path(inputs[-1]).exists():
        return inputs[:-1], inputs[-1]
    return inputs, None


def play(image_paths: Sequence[str], text: str | None = None, settings: pipeline.Settings = pipeline.Settings(),
         voice: str | None = None, *, seed: int = 0, fps: int = pipeline.LIVE_FPS, size: int = pipeline.LIVE_SIZE_PX,
         stdin: bool = True, headless: bool = False, max_seconds: float | None = None,
         audio: str | None = None) -> int:
    """Open the live window (``imagetalk play``); return the exit code.

    ``text``, if given, is spoken once the window is up; with ``audio``, the recording there is spoken
    instead, ``text`` its transcript (recognised if None). Lines typed in the
    terminal are spoken too when ``stdin`` is set. Raises ImageTalkError (with
    its exit code) if the first image cannot be read or has no face, or if
    pygame or a display is missing.
    """
    pg = load_pygame()
    try:
        player = LivePlayer(image_paths, settings, voice, seed=seed, fps=fps, size=size, headless=headless,
                            stdin=stdin and sys.stdin is not None)
    except pg.error as error:
        raise ImageTalkError(f"cannot open a window ({error}); run it in a desktop session, or set "
                             "SDL_VIDEODRIVER=dummy to run without one") from None
    with player:
        if audio is not None:
            player.say_recording(audio, text)
        elif text:
            player.say(text)
        if stdin:
            print("imagetalk: type Chinese text in the window or here and press Enter; Esc in the window quits",
                  file=sys.stderr)
        stats = player.run(max_seconds=max_seconds)
    print(f"imagetalk: {stats.frames} frames at {stats.fps:.0f} fps (could draw {stats.render_fps:.0f}), "
          f"{stats.utterances} utterances", file=sys.stderr)
    return 0
