"""The pygame window: the face on top, the prompt bar below, and what the keyboard does.

Keys are a table (:data:`KEYS`) from a key press to an action's name; the window does the actions
that edit the prompt (``enter``, ``backspace``, ``paste``, ``m``) and hands the others (``quit``,
``next_image``, ``toggle_overlay``, ``next_emotion``) to the callables it was given. Window events
are a second table, from pygame's event type to the method that takes it.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import subprocess
import threading
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import numpy as np

from imagetalk import pipeline
from imagetalk.errors import ImageTalkError

__all__ = ["Window", "KEYS", "ACTIONS", "BAR_PX", "find_cjk_font", "load_pygame"]

BAR_PX = 52
_HELP = "type Chinese, Enter speaks · Tab image · F1 mask · F2 emotion · F3 frame · Esc quits"

#: Key presses to actions: ``(pygame key, modifier or None)`` to an action's name, or None for "nothing".
#: A key held with a modifier is looked up with it first, then alone.
KEYS: dict[tuple[str, str | None], str | None] = {
    ("K_ESCAPE", None): "quit",
    ("K_RETURN", None): "enter",
    ("K_KP_ENTER", None): "enter",
    ("K_BACKSPACE", None): "backspace",
    ("K_TAB", None): "next_image",
    ("K_F1", None): "toggle_overlay",
    ("K_F2", None): "next_emotion",
    ("K_F3", None): "toggle_frame",
    ("K_v", "KMOD_CTRL"): "paste",
    ("K_INSERT", "KMOD_SHIFT"): "paste",
    ("K_m", None): "m",  # the overlay, while the prompt is empty
    ("K_m", "KMOD_CTRL"): None,
    ("K_m", "KMOD_ALT"): None,
}
_MODIFIERS = ("KMOD_CTRL", "KMOD_SHIFT", "KMOD_ALT")
#: The actions the window is given (the others are its own).
ACTIONS = ("quit", "next_image", "toggle_overlay", "next_emotion", "toggle_frame")


def load_pygame(headless: bool = False):
    """pygame, imported on first use; with ``headless``, SDL's drivers for no screen and no sound.

    Raises
    ------
    ImageTalkError
        If pygame is not installed, with the command that installs it.
    """
    if headless:
        for name, allowed in (("SDL_VIDEODRIVER", ("dummy", "offscreen")), ("SDL_AUDIODRIVER", ("dummy", "disk"))):
            if os.environ.get(name) not in allowed:  # keep another driver without a device if one was chosen
                os.environ[name] = "dummy"
    os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
    try:
        import pygame
    except ImportError:
        raise ImageTalkError("the live player needs pygame; install it with: pip install 'imagetalk[live]'"
                             ) from None
    return pygame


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


class Window:
    """A pygame window showing frames above a prompt line.

    Parameters
    ----------
    pygame : module
        pygame, imported (its display is initialised here).
    size_px : (int, int)
        ``(width, height)`` of the frames; the window is :data:`BAR_PX` taller.
    title : str
        What the caption names (the picture's file name).
    actions : mapping of str to callable
        A callable for each of :data:`ACTIONS`.
    say : callable
        Called with the prompt's text on Enter.

    Attributes
    ----------
    typed : str
        The prompt's text.
    composing : str
        The IME's composition, not yet committed.
    message : str
        A problem to show instead of the help line, until the next Enter. Its first line goes in the bar;
        any further lines (the ``/voices`` list) are drawn over the top of the face.
    """

    def __init__(self, pygame, size_px: tuple[int, int], title: str, actions: Mapping[str, Callable[[], object]],
                 say: Callable[[str], None]) -> None:
        missing = set(ACTIONS) - set(actions)
        if missing:
            raise ValueError(f"the window needs actions for {sorted(missing)}")
        self._pg = pg = pygame
        self.typed = self.composing = self.message = ""
        self._swallow: str | None = None
        self._say = say
        self.actions: dict[str, Callable[[], object]] = {
            **actions, "enter": self.enter, "backspace": self.backspace, "paste": self.paste, "m": self._m}
        self._keys = {(getattr(pg, key), getattr(pg, mod) if mod else 0): action for (key, mod), action in KEYS.items()}
        self._modifiers = [getattr(pg, mod) for mod in _MODIFIERS]
        self._events: dict[int, Callable[[object], None]] = {
            pg.QUIT: lambda event: self.actions["quit"](), pg.KEYDOWN: self._keydown,
            pg.TEXTINPUT: self._text, pg.TEXTEDITING: self._editing}
        pg.display.init()
        pg.font.init()
        self.size: tuple[int, int] = (0, 0)
        self.screen = None
        self._open(size_px, title)
        font_path = find_cjk_font()
        self.cjk = font_path is not None
        self._font = pg.font.Font(font_path, 22)
        self._small = pg.font.Font(font_path, 15)
        self._bar_key: tuple | None = None
        self._bar = None
        self._pinyin_cache: dict[str, str] = {}
        self._pinyin_job: threading.Thread | None = None
        with contextlib.suppress(pg.error):
            pg.key.start_text_input()
        self._scrap = False
        try:  # the clipboard needs a window
            pg.scrap.init()
            self._scrap = True
        except (pg.error, AttributeError, NotImplementedError):
            pass

    # ------------------------------------------------------------------ events

    def handle_events(self) -> None:
        """Take every pending window event: keys do their actions, text goes to the prompt."""
        for event in self._pg.event.get():
            handler = self._events.get(event.type)
            if handler is not None:
                handler(event)

    def action_for(self, key: int, mod: int = 0) -> str | None:
        """The name of what a key press does (from :data:`KEYS`), or None."""
        for bit in self._modifiers:
            if mod & bit and (key, bit) in self._keys:
                return self._keys[key, bit]
        return self._keys.get((key, 0))

    def post_key(self, name: str, ctrl: bool = False) -> None:
        """Post a key press as pygame would: ``return``, ``backspace``, ``tab``, ``f1`` to ``f3``, ``m``, ``escape``."""
        pg = self._pg
        key = getattr(pg, f"K_{name}" if len(name) == 1 else f"K_{name.upper()}")
        mod = pg.KMOD_CTRL if ctrl else pg.KMOD_NONE
        pg.event.post(pg.event.Event(pg.KEYDOWN, key=key, mod=mod, unicode="", scancode=0))

    def post_text(self, text: str) -> None:
        """Post typed (or IME-committed) text as a pygame TEXTINPUT event."""
        self._pg.event.post(self._pg.event.Event(self._pg.TEXTINPUT, text=text))

    def _keydown(self, event) -> None:
        self._swallow = None
        action = self.action_for(event.key, getattr(event, "mod", 0))
        if action is not None:
            self.actions[action]()

    def _text(self, event) -> None:
        if self._swallow is not None and event.text.lower() == self._swallow:
            self._swallow = None
            return
        self._swallow = None
        self.typed += event.text
        self.composing = ""

    def _editing(self, event) -> None:
        self.composing = event.text

    # ------------------------------------------------------------------ the prompt's own actions

    def enter(self) -> None:
        """Speak the prompt and empty it (not while the IME is composing: Enter commits there)."""
        if not self.composing:
            text, self.typed = self.typed, ""
            self.message = ""
            self._say(text)

    def backspace(self) -> None:
        if not self.composing:
            self.typed = self.typed[:-1]

    def paste(self, text: str | None = None) -> None:
        """Add the clipboard's text (or ``text``) to the prompt."""
        if text is None:
            text = self._clipboard()
        if text:
            self.typed += text.replace("\r\n", "\n").replace("\r", "\n")

    def _m(self) -> None:
        if not self.typed and not self.composing:
            self.actions["toggle_overlay"]()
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

    # ------------------------------------------------------------------ drawing

    def show(self, frame: np.ndarray, title: str, status: Sequence[str]) -> None:
        """Draw ``frame`` (``(H, W, 3)`` uint8 RGB) with the prompt bar under it, and flip.

        ``status`` is shown on the bar's second line (empty parts are left out). A frame of
        another size makes the window again at that size.
        """
        pg = self._pg
        frame = np.ascontiguousarray(frame)
        height, width = frame.shape[:2]
        if (width, height) != self.size:
            self._open((width, height), title)
        self.screen.blit(pg.image.frombuffer(frame, (width, height), "RGB"), (0, 0))
        if "\n" in self.message:
            self.screen.blit(self._message_panel(), (0, 0))
        self.screen.blit(self._prompt_bar(title, tuple(status)), (0, height))
        pg.display.flip()

    def close(self) -> None:
        with contextlib.suppress(self._pg.error):
            self._pg.key.stop_text_input()
        self._pg.display.quit()

    def _open(self, size_px: tuple[int, int], title: str) -> None:
        self.size = size_px
        self.screen = self._pg.display.set_mode((size_px[0], size_px[1] + BAR_PX))
        self._pg.display.set_caption(f"Image Talk — {title}")
        self._bar_key = None

    def _prompt_bar(self, title: str, status: tuple[str, ...]):
        key = (self.typed, self.composing, self.message, title, status, self.size)
        if key == self._bar_key:
            return self._bar
        pg = self._pg
        # The window manager's font usually has Chinese glyphs even when no font file is found here.
        pg.display.set_caption(f"Image Talk — {title}"
                               + (f" — {self.typed}{self.composing}" if self.typed or self.composing else ""))
        bar = pg.Surface((self.size[0], BAR_PX))
        bar.fill((24, 26, 30))
        line = self.shown(self.typed) + (f"[{self.shown(self.composing)}]" if self.composing else "")
        bar.blit(self._fit_text(self._font, "> " + line + "▏" if line else "> ", (235, 235, 235)), (6, 4))
        status_line = " · ".join(part for part in (title, *status) if part)
        message = self.message.split("\n", 1)[0]
        bar.blit(self._fit_text(self._small, message or (status_line + " — " + _HELP), (150, 160, 170)),
                 (6, BAR_PX - 20))
        self._bar_key, self._bar = key, bar
        return bar

    def _message_panel(self):
        """The message's lines after the first, on a dark translucent panel (cached while it stays)."""
        key = (self.message, self.size)
        if getattr(self, "_panel_key", None) != key:
            pg, lines = self._pg, self.message.split("\n")[1:]
            step = self._small.get_linesize()
            panel = pg.Surface((self.size[0], min(self.size[1], step * len(lines) + 8)), pg.SRCALPHA)
            panel.fill((0, 0, 0, 200))
            for row, line in enumerate(lines):
                panel.blit(self._fit_text(self._small, line, (225, 228, 232)), (6, 4 + row * step))
            self._panel_key, self._panel = key, panel
        return self._panel

    def _fit_text(self, font, text: str, colour: tuple[int, int, int]):
        limit = self.size[0] - 12
        surface = font.render(text, True, colour)
        while surface.get_width() > limit and len(text) > 4:
            text = "…" + text[len(text) // 4 + 1:]  # show the end, where the typing is
            surface = font.render(text, True, colour)
        return surface

    def shown(self, text: str) -> str:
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
