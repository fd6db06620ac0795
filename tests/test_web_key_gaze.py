"""The expression editor's gaze sliders in a real browser: they turn the edited key frame's eyes on the page, are
saved with it and restored, and speech with that emotion streams frames whose gaze track is turned."""

from __future__ import annotations

import time

import numpy as np
import pytest

pytest.importorskip("fastapi")
pytest.importorskip("uvicorn")
pytest.importorskip("playwright.sync_api")

from imagetalk import pipeline  # noqa: E402

pytestmark = pytest.mark.slow

MASK = pipeline.load_talk_mask()
LOOK = (15.0, -8.0)  # sad: down and to the image's right


def _slide(page, axis: str, value: float) -> None:
    page.eval_on_selector(f"#gaze-{axis}", f"(e) => {{ e.value = '{value}'; e.dispatchEvent(new Event('input')); }}")


def _sliders(page) -> list[float]:
    return page.evaluate("() => ['x', 'y'].map((a) => Number(document.getElementById(`gaze-${a}`).value))")


def _edit(page, name: str) -> None:
    page.select_option("#expr-name", name)
    page.wait_for_function(f"() => window.imagetalk.exprName === '{name}'", timeout=60000)
    time.sleep(0.2)  # the sliders are set with the key frame


def _eyes_pixels(page) -> np.ndarray:
    """Both eyes' box (of the neutral mask) on the face canvas as drawn (WebGL copied into a 2D canvas)."""
    values = page.evaluate("""() => {
        const s = window.imagetalk, g = s.info.groups, v = s.neutral, [ox, oy] = s.crop;
        const ids = g.right_eye.concat(g.left_eye);
        const xs = ids.map((i) => (v[2 * i] - ox) * s.scale), ys = ids.map((i) => (v[2 * i + 1] - oy) * s.scale);
        const x = Math.floor(Math.min(...xs)) - 4, y = Math.floor(Math.min(...ys)) - 4;
        const w = Math.ceil(Math.max(...xs)) + 4 - x, h = Math.ceil(Math.max(...ys)) + 4 - y;
        const copy = document.createElement("canvas"); copy.width = w; copy.height = h;
        const ctx = copy.getContext("2d"); ctx.drawImage(document.getElementById("gl"), -x, -y);
        return Array.from(ctx.getImageData(0, 0, w, h).data);
    }""")
    return np.asarray(values, np.float64)


def test_the_gaze_sliders_set_save_and_stream_the_key_frames_gaze(open_page, server, astronaut_png):
    url, app = server
    lid = MASK.groups["right_eye_upper"][len(MASK.groups["right_eye_upper"]) // 2]
    with open_page(url) as page:
        page.set_input_files("#file", str(astronaut_png))
        page.wait_for_function("() => window.imagetalk.frames > 3 && window.imagetalk.eyesReady", timeout=60000)
        session = app.state.imagetalk.sessions.get(page.evaluate("() => window.imagetalk.sid"))
        info = page.evaluate("() => window.imagetalk.info.gaze")
        for axis, cap in zip("xy", (20.0, 12.0), strict=True):
            assert info[axis]["low"] == -cap and info[axis]["high"] == cap
            assert float(page.get_attribute(f"#gaze-{axis}", "max")) == cap
        assert page.is_disabled("#gaze-x"), "no key frame edited: no gaze to set"

        page.check("#edit-expr")
        _edit(page, "sad")
        assert _sliders(page) == [0.0, 0.0] and not page.is_disabled("#gaze-y")
        lid_before = page.evaluate(f"() => window.imagetalk.expr[{2 * lid + 1}]")
        ahead = _eyes_pixels(page)
        _slide(page, "x", LOOK[0])
        _slide(page, "y", LOOK[1])
        # The page's eyes look there at once; the server's pose brings the upper lid down with the look.
        page.wait_for_function(f"() => {list(LOOK)}.every((v, i) => window.imagetalk.gaze[i] === v)", timeout=60000)
        page.wait_for_function(f"() => window.imagetalk.expr[{2 * lid + 1}] > {lid_before + 0.3}", timeout=60000)
        time.sleep(0.2)
        looking = _eyes_pixels(page)
        assert np.abs(looking - ahead).mean() > 1.0, "the WebGL eyes turned"

        page.click("#save-expr")
        page.wait_for_function("() => document.getElementById('pool-list').textContent.includes('sad')", timeout=60000)
        assert session.user_gaze == {"sad": LOOK}
        pool = page.evaluate("async () => (await (await fetch(`/api/s/${window.imagetalk.sid}/pool.json`)).json())")
        assert pool["gaze"] == {"sad": list(LOOK)}
        # Another key frame has its own gaze (none); the saved one comes back with "sad".
        _edit(page, "happy")
        assert _sliders(page) == [0.0, 0.0]
        _edit(page, "sad")
        assert _sliders(page) == list(LOOK)
        page.uncheck("#edit-expr")
        page.wait_for_function("() => window.imagetalk.expr === null", timeout=60000)

        # Speech held sad, at full strength: the streamed gaze track is turned by the key frame's gaze.
        page.select_option("#voice", "espeak")
        page.select_option("#emotion", "sad")
        page.eval_on_selector("#strength", "(e) => { e.value = '1'; e.dispatchEvent(new Event('change')); }")
        page.fill("#text", "你好，今天天氣很好，我們去公園散步吧。")
        page.click("#speak")
        page.wait_for_function("() => { const u = window.imagetalk.utt; return u && u.done && !u.active; }",
                               timeout=60000)
        stream = page.evaluate("() => { const s = window.imagetalk.utt.stream; return { fps: s.fps, frames: s.frames, "
                               "gaze: Array.from(s.gaze.subarray(0, 2 * s.frames)) }; }")
        gaze = np.asarray(stream["gaze"]).reshape(-1, 2)
        timeline = next(reversed(session.utterances.values())).timeline
        view = session.posing_view()
        times = np.arange(stream["frames"]) / stream["fps"]
        expected = np.array([view.gaze(timeline, t) for t in times])
        plain = pipeline.FaceView.of(session.face)  # the packaged key frames, without the user's gaze
        model = np.array([plain.gaze(timeline, t) for t in times])
        assert np.abs(gaze - expected).max() <= 0.13, "the stream carries FaceView.gaze"
        middle = np.zeros(len(times), bool)
        middle[len(times) // 4: 3 * len(times) // 4] = True
        # Where the gaze model already looks so far that the key frame's look would pass the caps (20° and 12°),
        # the caps hold both alike: only frames with room for the whole look show it.
        room = middle & (model[:, 0] + LOOK[0] < 20.0) & (model[:, 1] + LOOK[1] > -12.0)
        assert room.sum() >= max(5, 0.1 * middle.sum()), (room.sum(), middle.sum())
        turn = (expected - model)[room]
        assert np.median(turn[:, 0]) > 0.6 * LOOK[0] and np.median(turn[:, 1]) < 0.6 * LOOK[1], np.median(turn, axis=0)

        # Forget: the key frame's own gaze again (none), on the page and on the server.
        page.check("#edit-expr")
        _edit(page, "sad")
        page.click("#forget-expr")
        page.wait_for_function("() => document.getElementById('gaze-x').value === '0'", timeout=60000)
        assert _sliders(page) == [0.0, 0.0] and session.user_gaze == {}
