"""The web API, one router per concern (all under ``/api``; see docs/web.md, Protocol).

* :mod:`~imagetalk.web.routes.files`: ping, info, the face upload and its picture.
* :mod:`~imagetalk.web.routes.speak`: speak (streamed), prepare, the idle loop, the MP4.
* :mod:`~imagetalk.web.routes.recording`: the user's own recording, spoken (streamed as speak).
* :mod:`~imagetalk.web.routes.mask`: the mask editor (paper §5.2, Figure 7) and mask files.
* :mod:`~imagetalk.web.routes.expressions`: the expression editor (paper §2.1) and the pool file.
"""

from imagetalk.web.routes import expressions, files, mask, recording, speak

ROUTERS = (files.router, speak.router, recording.router, mask.router, expressions.router)

__all__ = ["ROUTERS"]
