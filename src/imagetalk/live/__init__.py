"""The live player: a window in which one still face idles, blinks and speaks typed text with sound.

:mod:`~imagetalk.live.clock` and :mod:`~imagetalk.live.schedule` need no pygame; the player and its
window do, and are imported on first use.
"""

from __future__ import annotations

__all__ = ["LivePlayer", "LiveStats", "play", "split_inputs", "find_cjk_font"]


def __getattr__(name: str):
    if name in __all__:
        from imagetalk.live import player

        return getattr(player, name)
    raise AttributeError(name)
