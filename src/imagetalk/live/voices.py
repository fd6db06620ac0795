"""The live window's voice commands: ``/voices`` lists the voices by who is speaking, ``/voice NAME`` switches.

Typed in the prompt (or the terminal) like ``/audio``. ``/voices`` shows the groups (women, men, children, the
voices that are not neural) in the window's message area and prints them in the terminal; ``/voice NAME``
speaks from then on with that voice and has it say its sample line, and an unknown name is one line. The
groups and the sample lines are the web page's (``pipeline.voice_groups``).
"""

from __future__ import annotations

from collections.abc import Callable

from imagetalk import pipeline
from imagetalk.errors import SettingsError

__all__ = ["voice_list", "voice_command"]


def voice_list() -> list[str]:
    """The lines ``/voices`` shows: a heading, then each group's title and its voices, one a line."""
    lines = ["voices (/voice NAME to choose):"]
    for group in pipeline.voice_groups(pipeline.list_voices()):
        lines.append(f"{group.title}:")
        lines.extend(f"  {voice.label}" for voice in group.voices)
    return lines


def _sample_of(name: str) -> str:
    listed = {voice.name: voice for group in pipeline.voice_groups(pipeline.list_voices()) for voice in group.voices}
    voice = listed.get(name) or listed.get("pool:DIR" if name.startswith("pool:") else "")
    return voice.sample if voice is not None else "你好。"


def voice_command(line: str, use: Callable[[str], None], say: Callable[[str], None]) -> str | None:
    """Carry out ``/voices`` or ``/voice NAME`` typed in the prompt; None for any other line.

    Parameters
    ----------
    line : str
        The prompt's text, stripped.
    use : callable (str) -> None
        Switches the window's voice; raises :class:`~imagetalk.errors.SettingsError` for an unknown name.
    say : callable (str) -> None
        Speaks a text after what is being said (the sample line, in the new voice).

    Returns
    -------
    str or None
        What to show in the window's message area and the terminal (its first line goes in the prompt bar,
        the others over the face), or None if ``line`` is not a voice command.
    """
    if line == "/voices":
        return "\n".join(voice_list())  # the window's note is printed in the terminal too
    if line != "/voice" and not line.startswith("/voice "):
        return None
    name = line[len("/voice"):].strip()
    if not name:
        return "/voice needs a name: /voice NAME; /voices lists them"
    try:
        use(name)
    except SettingsError as error:
        return str(error)
    say(_sample_of(name))
    return f"voice: {name}"
