"""The browser front end of Image Talk (``imagetalk serve``)."""

from imagetalk.web.app import create_app, serve

__all__ = ["create_app", "serve"]
