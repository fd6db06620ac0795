"""Image Talk: make one still face image talk Mandarin Chinese.

A modern implementation of Perng, Wu and Ouhyoung, "Image Talk: a real time
synthetic talking head using one single image with Chinese text-to-speech
capability" (National Taiwan University, 1998).

>>> import imagetalk  # doctest: +SKIP
>>> imagetalk.say("face.jpg", "你好，我是孫中山。").save("hello.mp4")  # doctest: +SKIP
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

from imagetalk.errors import ImageTalkError

if TYPE_CHECKING:
    from imagetalk.pipeline import Face, Settings, Video, animate, fit_face, read_face, say, speak

__all__ = ["say", "speak", "animate", "fit_face", "read_face", "Face", "Settings", "Video", "ImageTalkError"]
__version__ = "0.1.0"

# The pipeline is imported on first use of one of its names, not with the package: importing any stage
# (`import imagetalk.speech`) runs this file first, and the pipeline pulls in every stage, numba and LiteRT
# (most of a second).
_FROM_PIPELINE = frozenset(__all__) - {"ImageTalkError"}

# The function animate shares its name with the subpackage imagetalk.animate, whose first import binds
# the package's attribute to the module. Import that (empty) subpackage now and drop the binding, so that
# imagetalk.animate is the function, as it was when this file imported the pipeline eagerly.
importlib.import_module("imagetalk.animate")
del globals()["animate"]


def __getattr__(name: str) -> object:
    if name in _FROM_PIPELINE:
        value = getattr(importlib.import_module("imagetalk.pipeline"), name)
        globals()[name] = value  # once found, an ordinary attribute
        return value
    raise AttributeError(f"module 'imagetalk' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
