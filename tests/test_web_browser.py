"""The web page in a real browser: Debian's headless Chromium driven by Playwright.

Skipped cleanly where /usr/bin/chromium, Playwright or the web extras are missing. Screenshots go to
test-output/ (or $IMAGETALK_TEST_OUTPUT) for a person to look at.
"""

from __future__ import annotations

import math
import os
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("fastapi")
pytest.importorskip("uvicorn")
sync_api = pytest.importorskip("playwright.sync_api")

from web_pages import mouth_pixels as _mouth_pixels  # noqa: E402

from imagetalk import pipeline  # noqa: E402
from imagetalk.face.edit import drag_fitted, move_box  # noqa: E402
from imagetalk.face.mask import load_talk_mask  # noqa: E402
from imagetalk.web.app import warm_up  # noqa: E402

pytestmark = pytest.mark.slow

# Screenshots for a person to look at go to the test output, never into the sources
# (docs/web_*.png are copies chosen by hand).
SHOTS = Path(os.environ.get("IMAGETALK_TEST_OUTPUT", Path(__file__).resolve().parents[1] / "test-output"))
MASK = load_talk_mask()


def _shot(name: str) -> Path:
    SHOTS.mkdir(parents=True, exist_ok=True)
    return SHOTS / name


@pytest.fixture()
def page(open_page, server, astronaut_png):
    url, _app = server
    with open_page(url) as page:
        page.set_input_files("#file", str(astronaut_png))
        page.wait_for_function("() => window.imagetalk.idle !== null && window.imagetalk.frames > 3", timeout=60000)
        yield page


def test_the_face_talks_with_sound_and_its_mouth_moves(page):
    assert page.evaluate("() => window.imagetalk.renderer.kind") == "webgl"
    for name in ("voice", "emotion"):
        assert page.locator(f"#{name} option").count() >= 2
    page.select_option("#voice", "espeak")
    page.uncheck("#blink")
    page.uncheck("#show-mask")
    for name in ("jitter", "head"):
        page.eval_on_selector(f"#{name}", "(e) => { e.value = '0'; e.dispatchEvent(new Event('change')); }")
    time.sleep(1.0)  # the new still idle stream
    still = [_mouth_pixels(page) for _ in range(2)]
    assert np.abs(still[0] - still[1]).max() <= 2, "with blink, head and jitter off the idle mouth stays still"
    page.fill("#text", "八百標兵奔北坡，炮兵並排北邊跑。")
    page.press("#text", "Enter")  # Enter speaks
    page.wait_for_function("() => window.imagetalk.speaking", timeout=30000)
    samples, times = [], []
    for _ in range(10):
        samples.append(_mouth_pixels(page))
        times.append(page.evaluate("() => window.imagetalk.utt.time"))  # the utterance's time, from the sound
        time.sleep(0.12)
    page.screenshot(path=str(_shot("web_talking.png")))
    changes = [np.abs(a - b).mean() for a, b in zip(samples, samples[1:], strict=False)]
    assert max(changes) > 3.0, f"the mouth region should change while speaking: {changes}"
    assert sum(change > 1.0 for change in changes) >= 3
    assert times == sorted(times) and times[-1] - times[0] > 0.6, times
    page.wait_for_function("() => !window.imagetalk.speaking", timeout=30000)
    time.sleep(0.1)  # the last part's "ended" event
    utt = page.evaluate("""() => { const u = window.imagetalk.utt;
        return {duration: u.duration, time: u.time, segments: u.segments, parts: u.parts, late: u.late}; }""")
    segments = utt["segments"]
    assert len(segments) >= 3, "two clauses, then the silent tail: several parts"
    assert sum(seg["duration"] for seg in segments) == pytest.approx(utt["duration"], abs=1e-6)
    for before, after in zip(segments, segments[1:], strict=False):
        assert after["when"] == pytest.approx(before["when"] + before["duration"], abs=1e-6), "back to back"
        assert after["offset"] == pytest.approx(before["offset"] + before["duration"], abs=1e-6)
    assert all(seg["ahead"] > 0 for seg in segments) and utt["late"] == 0, "every part was started ahead of time"
    # Played for the whole sum of the parts: from the first part's start to the end of the last.
    played = segments[-1]["ended"] - segments[0]["when"]
    assert played == pytest.approx(utt["duration"], abs=0.15)
    assert utt["time"] == pytest.approx(utt["duration"], abs=1e-6), "the pose followed the sound to its end"
    frames = page.evaluate("() => window.imagetalk.utt.stream.frames")
    assert frames == math.ceil(utt["duration"] * 30 - 1e-9), "the vertex stream covers the whole sound"
    status = page.text_content("#status")
    assert "first sound after" in status and "the lips moving after" in status and f"in {len(segments)} parts" in status


@pytest.fixture()
def neural(server):
    try:
        pipeline.speak("你好", "neural")
    except Exception as error:  # noqa: BLE001 - no models here (no network)
        pytest.skip(f"the neural voice is not available: {error}")
    warm_up(server[1], ("neural",))  # before the page opens, so that it opens its sound output at the voice's rate


def _record_sound(page) -> None:
    """Record what the page plays (everything goes through one gain node) with a script processor."""
    page.evaluate("""() => {
        const s = window.imagetalk.sound, rec = window.recorded = [];
        const tap = s.ctx.createScriptProcessor(2048, 1, 1);
        tap.onaudioprocess = (e) => rec.push(Array.from(e.inputBuffer.getChannelData(0)));
        s.out.connect(tap); tap.connect(s.ctx.destination); window.tap = tap;
    }""")


def _speak_and_wait(page, text: str) -> dict:
    page.fill("#text", text)
    page.click("#speak")
    # Finished: all parts in, played, and back to idle.
    page.wait_for_function("() => { const u = window.imagetalk.utt; return u && u.done && u.playing && !u.active; }",
                           timeout=30000)
    time.sleep(0.5)  # the last part's "ended", and the recording's last block
    return page.evaluate("""() => { const u = window.imagetalk.utt;
        return {key: u.key, marks: u.marks, segments: u.segments, late: u.late, duration: u.duration,
                rate: window.imagetalk.sound.ctx.sampleRate}; }""")


def test_parts_play_back_to_back_sample_for_sample(page, server):
    _url, app = server
    page.select_option("#voice", "espeak")
    time.sleep(0.3)
    _record_sound(page)
    result = _speak_and_wait(page, "你好，我是孫中山。歡迎來到台灣。")
    heard = np.concatenate([np.asarray(block, np.float32) for block in page.evaluate("() => window.recorded")])
    segments = result["segments"]
    assert len(segments) >= 4 and result["late"] == 0, "three clauses and the tail, each started ahead of time"
    assert result["rate"] == 22050, "the sound output runs at the voice's rate"
    session = app.state.imagetalk.sessions.get(page.evaluate("() => window.imagetalk.sid"))
    speech = session.utterances[result["key"]].speech
    assert sum(seg["samples"] for seg in segments) == len(speech.audio)
    expected = (np.round(np.clip(speech.audio, -1, 1) * 32767) / 32767).astype(np.float32)
    first = int(np.argmax(np.abs(expected) > 0.01))
    at = int(np.argmax(np.abs(heard) > 0.01)) - first
    assert at >= 0 and at + len(expected) <= len(heard), "the whole utterance was recorded"
    played = heard[at:at + len(expected)]
    # Sample for sample the utterance: no gap, overlap, click or resampling at the parts' seams.
    assert np.abs(played - expected).max() < 1e-6
    assert not heard[:at].any() and not heard[at + len(expected):].any()


def test_with_the_neural_voice_the_sound_starts_before_the_whole_sentence_exists(neural, page):
    page.select_option("#voice", "neural")
    result = _speak_and_wait(page, "你好，我是孫中山。歡迎來到台灣。")
    assert result["rate"] == 24000
    assert len(result["segments"]) >= 4, "three clause parts (the first clause in two) and the tail"
    marks = result["marks"]
    assert marks["firstPart"] <= marks["audio"] < marks["lastPart"], marks
    assert marks["audio"] <= marks["motion"] + 20, "motion starts with the sound (to within a frame)"
    assert "first sound after" in page.text_content("#status")


def test_speak_uses_the_first_part_made_while_the_text_was_typed(page):
    page.select_option("#voice", "espeak")
    page.fill("#text", "今天天氣很好。")  # a paste-like input: the page asks for the first part at once
    page.wait_for_function("() => { const s = window.imagetalk; return s.prepared !== null && "
                           "s.prepared === s.preparedKey; }", timeout=20000)
    result = _speak_and_wait(page, "今天天氣很好。")
    # The server answers from the part it made ahead: well under the time to make one (the 100 ms it usually
    # takes was exceeded once on a loaded 2-core CI machine, at 107 ms; the prepared flag is what shows the reuse).
    assert result["marks"]["prepared"] is True and result["marks"]["server"] < 150, result["marks"]
    assert result["duration"] > 1.0 and result["late"] == 0
    # Switched off (a comparison switch, behind the page's debug flag), Speak makes it all afresh.
    page.evaluate("() => { window.imagetalkDebug = { prepare: false }; }")
    assert _speak_and_wait(page, "今天天氣很好。")["marks"]["prepared"] is False


def test_bad_input_shows_a_readable_message(page, tmp_path):
    bad = tmp_path / "face.png"
    bad.write_text("not an image at all")
    page.set_input_files("#file", str(bad))
    page.wait_for_selector("#error:not([hidden])")
    assert "not a PNG, JPEG" in page.text_content("#error")
    assert page.evaluate("() => window.imagetalk.frames > 0")  # the old face is still drawn


def test_dragging_the_box_and_a_vertex_saves_the_figure_7_mask(page, server, astronaut):
    _url, app = server
    page.check("#edit-mask")
    page.check("#force")
    sid = page.evaluate("() => window.imagetalk.sid")
    session = app.state.imagetalk.sessions.get(sid)
    auto = session.face.mask
    rect = page.locator("#overlay").bounding_box()
    scale = page.evaluate("() => window.imagetalk.scale")

    def screen(point):
        return rect["x"] + point[0] * scale, rect["y"] + point[1] * scale

    # Drag the box by a point inside it that is far from every vertex.
    x, y, w, h = page.evaluate("() => window.imagetalk.box")
    angle = auto.angle_rad
    rotate = np.array([[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]])
    candidates = [rotate @ [x + w * u, y + h * v] for u in np.linspace(0.1, 0.9, 17) for v in np.linspace(0.1, 0.9, 17)]
    face = auto.vertices_px[MASK.roles == "face"]
    grab = max(candidates, key=lambda p: np.min(np.linalg.norm(face - p, axis=1)))
    shift = np.array([12.0, -7.0])
    page.mouse.move(*screen(grab))
    page.mouse.down()
    for step in (0.3, 0.6, 1.0):
        page.mouse.move(*screen(grab + step * shift))
    page.mouse.up()
    page.wait_for_function("() => window.imagetalk.undo === 1", timeout=10000)
    dq = rotate.T @ shift
    boxed = move_box(auto, (x + dq[0], y + dq[1], w, h))
    assert np.allclose(session.face.mask.vertices_px, boxed.vertices_px, atol=1e-3)

    # Drag a mouth corner with force: the saved mask follows drag_with_force (paper Figure 7).
    corner = MASK.groups["mouth_corners"][1]
    start = boxed.vertices_px[corner]
    target = start + [5.0, 3.0]
    page.mouse.move(*screen(start))
    page.mouse.down()
    page.mouse.move(*screen(start + [2.0, 1.0]))
    page.mouse.move(*screen(target))
    time.sleep(0.3)
    page.screenshot(path=str(_shot("web_editor.png")))
    page.mouse.up()
    page.wait_for_function("() => window.imagetalk.undo === 2", timeout=10000)
    expected = drag_fitted(boxed, MASK, corner, tuple(target), force=True)
    saved = page.evaluate("""async () => (await (await fetch(`/api/s/${window.imagetalk.sid}/mask.json`)).json())""")
    assert np.allclose(saved["vertices"], expected.vertices_px, atol=1e-3)
    moved = np.abs(np.asarray(saved["vertices"]) - boxed.vertices_px).max(axis=1) > 1e-6
    assert moved.sum() > 10, "drag with force moves the neighbours too"
    assert not moved[MASK.roles == "guard"].any()
    # The face keeps moving (idle stream) while it is edited.
    first = page.evaluate("() => Array.from(window.imagetalk.shown || [])")
    time.sleep(0.4)
    assert first != page.evaluate("() => Array.from(window.imagetalk.shown || [])")
    page.click("#undo")
    page.wait_for_function("() => window.imagetalk.undo === 1", timeout=10000)
    assert np.allclose(session.face.mask.vertices_px, boxed.vertices_px, atol=1e-3)
    page.click("#reset")
    page.wait_for_function("() => window.imagetalk.undo === 2", timeout=10000)
    assert np.allclose(session.face.mask.vertices_px, pipeline.fit_face(astronaut).mask.vertices_px, atol=1e-3)


def test_expression_editor_live_and_saved(page):
    page.check("#edit-expr")
    page.wait_for_function("() => window.imagetalk.expr !== null", timeout=10000)
    lip = MASK.groups["inner_lip_lower"][len(MASK.groups["inner_lip_lower"]) // 2]
    before = page.evaluate(f"() => [window.imagetalk.expr[{2 * lip}], window.imagetalk.expr[{2 * lip + 1}]]")
    rect = page.locator("#overlay").bounding_box()
    scale = page.evaluate("() => window.imagetalk.scale")
    page.mouse.move(rect["x"] + before[0] * scale, rect["y"] + before[1] * scale)
    page.mouse.down()
    page.mouse.move(rect["x"] + before[0] * scale, rect["y"] + (before[1] + 6) * scale)
    page.mouse.up()
    after = page.evaluate(f"() => [window.imagetalk.expr[{2 * lip}], window.imagetalk.expr[{2 * lip + 1}]]")
    assert after[1] == pytest.approx(before[1] + 6, abs=0.01)
    page.click("#save-expr")
    page.wait_for_function("() => !document.getElementById('download-pool').disabled", timeout=10000)
    page.screenshot(path=str(_shot("web_expression.png")))
    pool = page.evaluate("""async () => (await (await fetch(`/api/s/${window.imagetalk.sid}/pool.json`)).json())""")
    assert list(pool["expressions"]) == ["open"]


def _canvas_pixels(page) -> np.ndarray:
    """The face canvas as drawn (WebGL copied into a 2D canvas), ``(h, w, 3)``."""
    width, height, values = page.evaluate("""() => {
        const gl = document.getElementById("gl"), copy = document.createElement("canvas");
        copy.width = gl.width; copy.height = gl.height;
        const ctx = copy.getContext("2d"); ctx.drawImage(gl, 0, 0);
        return [gl.width, gl.height, Array.from(ctx.getImageData(0, 0, gl.width, gl.height).data)];
    }""")
    return np.asarray(values, np.float64).reshape(height, width, 4)[:, :, :3]


def test_a_tall_portrait_is_framed_and_can_be_shown_whole(page, server, tmp_path):
    import cv2
    import skimage.data

    canvas = np.full((1400, 600, 3), 70, np.uint8)  # a half-length portrait: the face is small in it
    canvas[:512, 44:556] = skimage.data.astronaut()
    path = tmp_path / "tall.png"
    cv2.imwrite(str(path), cv2.cvtColor(canvas, cv2.COLOR_RGB2BGR))
    old = page.evaluate("() => window.imagetalk.sid")
    page.set_input_files("#file", str(path))
    page.wait_for_function(f"() => window.imagetalk.sid !== {old!r} && window.imagetalk.frames > 3", timeout=60000)
    _url, app = server
    face = app.state.imagetalk.sessions.get(page.evaluate("() => window.imagetalk.sid")).face
    assert page.input_value("#frame") == "bust"
    x0, y0, x1, y1 = pipeline.frame_box(face, "bust")
    assert page.evaluate("() => window.imagetalk.crop") == [x0, y0, x1, y1]
    page.uncheck("#show-mask")
    time.sleep(0.2)
    drawn = _canvas_pixels(page)
    height, width = drawn.shape[:2]
    assert abs(width / height - (x1 - x0) / (y1 - y0)) < 0.02
    # The canvas shows the crop, not the whole picture squeezed in (the idle face moves a little).
    expected = cv2.resize(canvas[y0:y1, x0:x1], (width, height), interpolation=cv2.INTER_AREA)
    whole = cv2.resize(canvas, (width, height), interpolation=cv2.INTER_AREA)
    assert np.abs(drawn - expected).mean() < 0.4 * np.abs(drawn - whole).mean()
    page.screenshot(path=str(_shot("web_frame_bust.png")))
    page.select_option("#frame", "full")
    page.wait_for_function("() => window.imagetalk.crop[3] === 1400", timeout=10000)
    time.sleep(0.2)
    drawn = _canvas_pixels(page)
    assert abs(drawn.shape[1] / drawn.shape[0] - 600 / 1400) < 0.02
    page.select_option("#frame", "face")
    page.wait_for_function("() => window.imagetalk.crop[2] - window.imagetalk.crop[0] === "
                           "window.imagetalk.crop[3] - window.imagetalk.crop[1]", timeout=10000)
    assert page.evaluate("() => window.imagetalk.frames > 0")


def _overlay_ink(page) -> int:
    """How many pixels of the mask overlay canvas are drawn on."""
    return page.evaluate("""() => { const c = document.getElementById('overlay');
        const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
        let n = 0; for (let i = 3; i < d.length; i += 4) n += d[i] > 0; return n; }""")


def test_the_mesh_is_a_tool_for_editing_not_drawn_over_a_speaking_face(page):
    assert not page.is_checked("#show-mask"), "the mesh is off when a face is loaded"
    time.sleep(0.3)
    assert _overlay_ink(page) == 0
    page.check("#show-mask")
    time.sleep(0.3)
    assert _overlay_ink(page) > 1000, "asked for, the mesh is drawn over the still face"
    page.select_option("#voice", "espeak")
    page.fill("#text", "八百標兵奔北坡，炮兵並排北邊跑。")
    page.press("#text", "Enter")
    page.wait_for_function("() => window.imagetalk.speaking", timeout=30000)
    time.sleep(0.2)
    assert _overlay_ink(page) == 0, "never over a face that speaks"
    page.wait_for_function("() => !window.imagetalk.speaking", timeout=30000)
    time.sleep(0.5)
    assert _overlay_ink(page) > 1000, "and back once it is silent"
