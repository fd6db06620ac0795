"""The voices as the web page and the live window list them: grouped by who is speaking, each with a sample line.

A voice's group and sample line follow from what the registry says about it (``sex``, ``age``, ``neural``,
``engine``), never from its name, so a new voice is listed rightly with no change here. The groups, their
order and the sample lines are data (:data:`VOICE_GROUPS`, :data:`SAMPLE_LINES`), kept in this one place: the
page receives them from ``/api/info`` and the live window reads them here.

>>> from imagetalk.speech import list_voices
>>> from imagetalk.speech.catalogue import voice_groups
>>> groups = voice_groups(list_voices())
>>> [group.key for group in groups]
['women', 'men', 'children', 'other']
>>> [(voice.label, voice.sample) for voice in groups[2].voices]
[('zm_yunxia: boy, commercial use ok', '你好，我是男孩的声音。')]
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

__all__ = ["VOICE_GROUPS", "SAMPLE_LINES", "ListedVoice", "VoiceGroup", "voice_groups", "listed_voice"]

#: The groups in the order they are listed: key and title. Neural voices by who they sound like; the others
#: (espeak's robotic voice, a pool of recorded syllables) in a group of their own.
VOICE_GROUPS: tuple[tuple[str, str], ...] = (
    ("women", "women"),
    ("men", "men"),
    ("children", "children"),
    ("other", "other: not neural, or recorded syllables"),
)

#: Who a voice sounds like, by ``(sex, age)``.
_WHO = {("female", "adult"): "woman", ("male", "adult"): "man", ("male", "child"): "boy",
        ("female", "child"): "girl"}

#: The short line each kind of voice says as its sample, naming its kind: by who it sounds like, and, for a
#: voice that is not neural, by its engine.
SAMPLE_LINES: dict[str, str] = {
    "woman": "你好，我是女声。",
    "man": "你好，我是男声。",
    "boy": "你好，我是男孩的声音。",
    "girl": "你好，我是女孩的声音。",
    "espeak-ng": "你好，我是机器合成的声音。",
    "pool": "你好，我是录音拼成的声音。",
}
_ANY_SAMPLE = "你好，我是这个声音。"


@dataclass(frozen=True)
class ListedVoice:
    """One voice as a list shows it.

    Attributes
    ----------
    name : str
        What ``--voice`` takes (``"zm_yunjian"``, ``"pool:DIR"``).
    who : str
        ``"woman"``, ``"man"``, ``"boy"``, ``"girl"``, or ``""`` where unknown (a pool).
    commercial : bool
        Whether its licence plainly allows commercial use.
    group : str
        The key of its group in :data:`VOICE_GROUPS`.
    sample : str
        The Chinese line it says as its sample (:data:`SAMPLE_LINES`).
    """

    name: str
    who: str
    commercial: bool
    group: str
    sample: str

    @property
    def label(self) -> str:
        """``"zm_yunjian: man, commercial use ok"``."""
        use = "commercial use ok" if self.commercial else "not for commercial use"
        return f"{self.name}: {self.who}, {use}" if self.who else f"{self.name}: {use}"


@dataclass(frozen=True)
class VoiceGroup:
    """One group of a voice list: its key, its title and its voices in the registry's order."""

    key: str
    title: str
    voices: tuple[ListedVoice, ...]


def listed_voice(voice) -> ListedVoice:
    """How a list shows ``voice``: a :class:`~imagetalk.speech.VoiceInfo` or :class:`~imagetalk.speech.VoiceSpec`
    (anything with ``name``, ``sex``, ``age``, ``neural``, ``engine`` and ``commercial``; a spec's ``label``,
    ``pool:DIR``, is its name)."""
    who = _WHO.get((voice.sex, voice.age), "")
    if not voice.neural:
        group, sample = "other", SAMPLE_LINES.get(voice.engine, _ANY_SAMPLE)
    else:
        group = "children" if voice.age == "child" else {"female": "women", "male": "men"}.get(voice.sex, "other")
        sample = SAMPLE_LINES.get(who, _ANY_SAMPLE)
    return ListedVoice(getattr(voice, "label", voice.name), who, voice.commercial, group, sample)


def voice_groups(voices: Iterable) -> list[VoiceGroup]:
    """``voices`` (``list_voices()`` or specs) grouped as :data:`VOICE_GROUPS` orders them; empty groups left out.

    Within a group the voices keep the order they were given in.
    """
    listed = [listed_voice(voice) for voice in voices]
    groups = [VoiceGroup(key, title, tuple(v for v in listed if v.group == key)) for key, title in VOICE_GROUPS]
    return [group for group in groups if group.voices]
