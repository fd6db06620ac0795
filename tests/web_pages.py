"""What the browser tests share: the page's face, the video's view of it, and the drawn mouth."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from imagetalk import pipeline


def page_view(page, app, path: str | Path, ready: str = "window.imagetalk.neutral !== null") -> pipeline.FaceView:
    """Open the face at ``path`` on the page, wait until it draws and ``ready`` (a JS expression) holds, and
    return the video's view of that face at the page's canvas size and crop."""
    page.set_input_files("#file", str(path))
    page.wait_for_function(f"() => window.imagetalk.frames > 3 && {ready}", timeout=60000)
    face = app.state.imagetalk.sessions.get(page.evaluate("() => window.imagetalk.sid")).face
    crop = tuple(page.evaluate("() => window.imagetalk.crop"))
    width, height = page.evaluate("() => [document.getElementById('gl').width, document.getElementById('gl').height]")
    view = pipeline.FaceView.of(face, size=max(width, height), crop_px=crop)
    assert view.size_px == (width, height)
    return view


def mouth_pixels(page) -> np.ndarray:
    """The drawn mouth region (from the WebGL canvas, copied into a 2D canvas), as an array."""
    values = page.evaluate("""() => {
        const s = window.imagetalk, g = s.info.groups, v = s.neutral, ids = g.outer_lip_upper.concat(g.outer_lip_lower);
        const xs = ids.map((i) => v[2 * i] * s.scale), ys = ids.map((i) => v[2 * i + 1] * s.scale);
        const x = Math.floor(Math.min(...xs)) - 2, y = Math.floor(Math.min(...ys)) - 2;
        const w = Math.ceil(Math.max(...xs)) + 2 - x, h = Math.ceil(Math.max(...ys)) + 6 - y;
        const copy = document.createElement("canvas"); copy.width = w; copy.height = h;
        const ctx = copy.getContext("2d"); ctx.drawImage(document.getElementById("gl"), -x, -y);
        return Array.from(ctx.getImageData(0, 0, w, h).data);
    }""")
    return np.asarray(values, dtype=np.float64)
