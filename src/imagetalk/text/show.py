"""How text is read, shown to a person: one line (``imagetalk pinyin``) or JSON (``--json``)."""

from __future__ import annotations

import dataclasses

from imagetalk.text.syllables import display_text, format_reading, to_items
from imagetalk.types import Syllable

__all__ = ["items_json", "reading_line"]


def items_json(text: str, script: str | None = None) -> list[dict[str, object]]:
    """The syllables and pauses of ``text`` as JSON-ready dictionaries (``imagetalk pinyin --json``).

    ``script`` (``"traditional"`` or ``"simplified"``) changes only how the text is shown.
    """
    result: list[dict[str, object]] = []
    for item in to_items(text):
        if isinstance(item, Syllable):
            result.append({"text": display_text(item.text, script), "pinyin": item.pinyin, "spoken": item.spoken,
                           "initial": item.initial, "final": item.final, "zhuyin": item.zhuyin,
                           "word": item.word})
        else:
            result.append({"pause": round(item.seconds, 3), "text": item.text})
    return result


def reading_line(text: str, script: str | None = None) -> str:
    """How ``text`` is read, on one line: the text, its Zhuyin and its spoken pinyin."""
    items = tuple(dataclasses.replace(item, text=display_text(item.text, script)) if isinstance(item, Syllable)
                  else item for item in to_items(text))
    return format_reading(items)
