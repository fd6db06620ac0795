"""Text stage: Chinese text (str or bytes) to syllables and pauses."""

from imagetalk.text.decode import decode_text
from imagetalk.text.syllables import read_number, skipped_characters, to_items, to_zhuyin

__all__ = ["decode_text", "to_items", "to_zhuyin", "read_number", "skipped_characters"]
