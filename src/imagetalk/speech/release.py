"""Letting go of the voices' models once a process has said all it will say."""

from __future__ import annotations

import sys

from imagetalk.files import return_freed_memory

__all__ = ["release_voices"]

# Only voices whose module is loaded can hold a model: the others are not imported just to be released.
_ENGINES = ("imagetalk.speech.neural", "imagetalk.speech.kokoro")


def release_voices() -> None:
    """Drop every loaded voice model and give its memory back to the system.

    The neural voice's interpreters hold about 140 MB once they have run, Kokoro's session more; a
    process that will not speak again (``imagetalk say``, once its speech is made) need not keep them
    while it draws the frames. A voice used later loads its model again, as on first use. Call it only
    when no speech is being made.
    """
    for name in _ENGINES:
        module = sys.modules.get(name)
        if module is not None:
            module.release_engine()
    return_freed_memory()
