"""The live player: a window in which one still face idles, blinks and speaks typed text with sound.

Only :mod:`imagetalk.live.player` needs pygame, and it is imported on first use.
"""

from __future__ import annotations

__all__ = ["LivePlayer", "LiveStats", "play"]


def __getattr__(name: str):
    if name in __all__:
        from imagetalk.live import player

        return getattr(player, name)
    raise AttributeError(name)
