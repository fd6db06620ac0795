"""Text stage: Chinese text (str or bytes) to syllables and pauses."""
