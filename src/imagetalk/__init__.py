"""Image Talk: make one still face image talk Mandarin Chinese.

A modern implementation of Perng, Wu and Ouhyoung, "Image Talk: a real time
synthetic talking head using one single image with Chinese text-to-speech
capability" (National Taiwan University, 1998).

>>> import imagetalk  # doctest: +SKIP
>>> imagetalk.say("face.jpg", "你好，我是孫中山。").save("hello.mp4")  # doctest: +SKIP
"""

from imagetalk.errors import ImageTalkError
from imagetalk.pipeline import Face, Settings, Video, animate, fit_face, read_face, say, speak

__all__ = ["say", "speak", "animate", "fit_face", "read_face", "Face", "Settings", "Video", "ImageTalkError"]
__version__ = "0.1.0"
