"""The web app: ``imagetalk serve`` (see docs/web.md).

The server owns the pipeline; the browser owns the drawing. Per face the server sends the image and the
fitted mask once; per utterance it streams the audio (WAV) and the vertex stream
(:mod:`imagetalk.web.codec`) part by part as the voice makes them (:mod:`imagetalk.web.streaming`), and
the page plays the parts back to back with Web Audio and warps the image with WebGL in time with the
sound's clock.

This module only puts the app together: the state (:mod:`imagetalk.web.state`), the middleware
(:mod:`imagetalk.web.middleware`), the error answers, the static page and the routers
(:mod:`imagetalk.web.routes`). Everything stands on :mod:`imagetalk.pipeline`; nothing of it is redone.
"""

from __future__ import annotations

import os
import socket
import threading
from pathlib import Path

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import FileResponse, JSONResponse, Response
from fastapi.staticfiles import StaticFiles
from starlette.exceptions import HTTPException as StarletteHTTPException

from imagetalk import pipeline
from imagetalk.errors import ImageTalkError, SettingsError
from imagetalk.web.middleware import BodyLimit, security_headers, session_in_use
from imagetalk.web.routes import ROUTERS
from imagetalk.web.sessions import SessionStore
from imagetalk.web.state import AppState, WebError, WebSettings

__all__ = ["create_app", "serve", "warm_up", "STATIC"]

STATIC = Path(__file__).resolve().parent / "static"
#: Room in a body for the multipart framing around the largest upload.
_FRAMING_BYTES = 64 * 1024


def create_app(max_sessions: int = 8, idle_s: float = 30 * 60, settings: WebSettings | None = None) -> FastAPI:
    """The FastAPI application: the page, its static files and the JSON API under ``/api``.

    Parameters
    ----------
    max_sessions : int
        Faces kept at once; the least recently used goes first.
    idle_s : float
        A session unused for this long is dropped.
    settings : WebSettings, optional
        Frame rate, lead and tail silence, limits (the defaults if ``None``).

    Returns
    -------
    FastAPI
        Its state, apart from every other app's, is ``app.state.imagetalk`` (an :class:`AppState`).
    """
    settings = settings or WebSettings()
    app = FastAPI(title="Image Talk", docs_url=None, redoc_url=None, openapi_url=None)
    app.state.imagetalk = AppState(SessionStore(max_sessions=max_sessions, idle_s=idle_s), settings)
    # Added last is outermost: the body limit sees a request first, the security headers an answer last.
    app.middleware("http")(security_headers)
    app.middleware("http")(session_in_use)
    app.add_middleware(BodyLimit, limit=settings.max_upload_bytes + _FRAMING_BYTES,
                       shown_limit=settings.max_upload_bytes)
    app.add_exception_handler(WebError, _web_error)
    app.add_exception_handler(ImageTalkError, _imagetalk_error)
    app.add_exception_handler(RequestValidationError, _invalid)
    app.add_exception_handler(StarletteHTTPException, _http_error)
    app.add_exception_handler(Exception, _crash)
    app.add_api_route("/", _index, methods=["GET"], include_in_schema=False)
    app.add_api_route("/favicon.ico", _favicon, methods=["GET"], include_in_schema=False)
    app.mount("/static", StaticFiles(directory=STATIC), name="static")
    for router in ROUTERS:
        app.include_router(router)
    return app


# ------------------------------------------------------------------ the page


def _index():
    return FileResponse(STATIC / "index.html", media_type="text/html")


def _favicon():
    return Response(status_code=204)


# ------------------------------------------------------------------ errors: always one line of JSON


def _error(status: int, message: str) -> JSONResponse:
    return JSONResponse({"error": " ".join(str(message).split()) or "error"}, status_code=status)


async def _web_error(_request: Request, exc: WebError) -> JSONResponse:
    return _error(exc.status, str(exc))


async def _imagetalk_error(_request: Request, exc: ImageTalkError) -> JSONResponse:
    return _error(400, str(exc))


async def _invalid(_request: Request, exc: RequestValidationError) -> JSONResponse:
    first = exc.errors()[0] if exc.errors() else {}
    where = ".".join(str(part) for part in first.get("loc", ())[1:] if isinstance(part, str)) or "request body"
    return _error(422, f"bad {where}: {first.get('msg', 'invalid value')}")


async def _http_error(_request: Request, exc: StarletteHTTPException) -> JSONResponse:
    return _error(exc.status_code, exc.detail if isinstance(exc.detail, str) else "request failed")


async def _crash(_request: Request, exc: Exception) -> JSONResponse:
    return _error(500, f"internal error ({type(exc).__name__}); please report it")


# ------------------------------------------------------------------ running it


def warm_up(app: FastAPI, voices: tuple[str, ...] = ("espeak", "neural")) -> None:
    """Load the voices before the first request (each takes a second or more to load).

    The voices are loaded once per process; ``app`` learns their sample rates, so that its page can open
    its sound output at the voice's rate before the first Speak.
    """
    state: AppState = app.state.imagetalk
    for voice in voices:
        try:
            with state.voice_lock:
                state.sample_rates[voice] = pipeline.speak("你好", voice).sample_rate
        except ImageTalkError:
            pass


def serve(host: str = "127.0.0.1", port: int = 8000) -> None:
    """Run the web app until interrupted; binds to this machine only unless ``host`` says otherwise."""
    import uvicorn

    if not 0 < int(port) < 65536:
        raise SettingsError(f"--port {port} is out of range; use 1 to 65535 (8000 is usual)")
    try:
        with socket.create_server((host, int(port))):
            pass
    except OSError as error:
        reason = os.strerror(error.errno) if error.errno else str(error)
        raise SettingsError(f"cannot listen on {host}:{port} ({reason}); choose another --port or --host") from None
    app = create_app()
    threading.Thread(target=warm_up, args=(app,), daemon=True).start()
    print(f"Image Talk: open http://{host}:{port}/ in a browser (Ctrl+C stops)")
    uvicorn.run(app, host=host, port=port, log_level="warning")
