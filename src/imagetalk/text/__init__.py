"""Text stage: Chinese text (str or bytes) to syllables and pauses."""

from imagetalk.text.decode import decode_text
from imagetalk.text.normalize import read_number
from imagetalk.text.readings import to_zhuyin
from imagetalk.text.syllables import display_text, format_reading, skipped_characters, to_items

__all__ = ["decode_text", "to_items", "to_zhuyin", "read_number", "skipped_characters", "display_text",
           "format_reading"]
