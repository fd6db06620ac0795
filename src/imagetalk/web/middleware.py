"""What wraps every request: the body limit, the security headers, and a session's in-use mark."""

from __future__ import annotations

import asyncio
import json
import time

from fastapi import Request

__all__ = ["CSP", "SECURITY_HEADERS", "BodyLimit", "security_headers", "session_in_use"]

CSP = ("default-src 'self'; script-src 'self'; style-src 'self'; img-src 'self' blob: data:; "
       "media-src 'self' blob:; connect-src 'self'; object-src 'none'; base-uri 'none'; "
       "frame-ancestors 'none'; form-action 'self'")
SECURITY_HEADERS = {"Content-Security-Policy": CSP, "X-Content-Type-Options": "nosniff",
                    "Referrer-Policy": "no-referrer", "X-Frame-Options": "DENY",
                    "Cross-Origin-Opener-Policy": "same-origin"}

_TOO_SLOW = "the upload arrived too slowly and was stopped; try again"


class BodyLimit:
    """Refuse request bodies over a limit, or arriving too slowly (a slow-loris upload ties up a worker).

    The size is counted as the body arrives, with or without Content-Length. After a few seconds' grace
    the body must keep coming at ``min_rate`` bytes per second on average, and no gap may exceed
    ``idle_s``.

    Parameters
    ----------
    app : ASGI app
    limit : int
        The largest body, in bytes.
    shown_limit : int
        The limit the user is told about in the refusal (the largest upload; the body may hold a little
        more, the multipart framing).
    min_rate, grace_s, idle_s : float
        Bytes per second on average after ``grace_s`` seconds; the longest gap, in seconds.
    """

    def __init__(self, app, limit: int, shown_limit: int, min_rate: float = 16 * 1024, grace_s: float = 5.0,
                 idle_s: float = 10.0) -> None:
        self.app, self.limit, self.min_rate, self.grace_s, self.idle_s = app, limit, min_rate, grace_s, idle_s
        self.too_large = f"the upload is larger than {shown_limit // (1024 * 1024)} MB; choose a smaller file"

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        for name, value in scope.get("headers", ()):
            if name == b"content-length" and value.isdigit() and int(value) > self.limit:
                return await _send_error(send, 413, self.too_large)
        # Read the whole body first (at most the limit), so that a refusal is a clean answer that closes the
        # connection, and the app itself never waits on a slow client.
        chunks: list[bytes] = []
        seen = 0
        started = time.monotonic()
        while True:
            try:
                message = await asyncio.wait_for(receive(), self.idle_s)
            except TimeoutError:
                return await _send_error(send, 408, _TOO_SLOW)
            if message["type"] == "http.disconnect":
                return None
            chunk = message.get("body", b"")
            seen += len(chunk)
            if seen > self.limit:
                return await _send_error(send, 413, self.too_large)
            chunks.append(chunk)
            if not message.get("more_body"):
                break
            elapsed = time.monotonic() - started
            if elapsed > self.grace_s and seen < self.min_rate * elapsed:
                return await _send_error(send, 408, _TOO_SLOW)
        body = b"".join(chunks)
        replayed = False

        async def replay():
            nonlocal replayed
            if not replayed:
                replayed = True
                return {"type": "http.request", "body": body, "more_body": False}
            return await receive()

        return await self.app(scope, replay, send)


async def _send_error(send, status: int, message: str) -> None:
    body = json.dumps({"error": message}).encode()
    headers = [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode()),
               (b"connection", b"close")]
    headers += [(k.lower().encode(), v.encode()) for k, v in SECURITY_HEADERS.items()]
    await send({"type": "http.response.start", "status": status, "headers": headers})
    await send({"type": "http.response.body", "body": body})


async def security_headers(request: Request, call_next):
    """Every answer gets the strict policy; API answers are never cached."""
    response = await call_next(request)
    for key, value in SECURITY_HEADERS.items():
        response.headers.setdefault(key, value)
    if request.url.path.startswith("/api/"):
        response.headers.setdefault("Cache-Control", "no-store")
    return response


async def session_in_use(request: Request, call_next):
    """A session is busy, not idle, while a request on it runs (a long video render must not expire it)."""
    parts = request.url.path.split("/")
    session_id = parts[3] if len(parts) > 3 and parts[1:3] == ["api", "s"] else None
    if session_id is None:
        return await call_next(request)
    store = request.app.state.imagetalk.sessions
    store.begin(session_id)
    try:
        return await call_next(request)
    finally:
        store.end(session_id)
