"""The web page's voice chooser: grouped by who is speaking, and a sample line said on the face.

``/api/info`` through TestClient; the page in headless Chromium (slow, skipped without it). Only espeak
speaks, so the test stays quick.
"""

from __future__ import annotations

import time

import pytest

from imagetalk import pipeline
from imagetalk.types import Syllable

pytest.importorskip("fastapi")

TITLES = ["women", "men", "children", "other: not neural, or recorded syllables"]


def _expected_groups() -> dict[str, list[str]]:
    """The page's voices by group, worked out here from the registry's own facts about each voice."""
    named = [spec for spec in pipeline.voices() if not spec.parametric]
    default = pipeline.Settings().voice
    named.sort(key=lambda spec: spec.name != default)  # the default first in its group

    def group(spec) -> str:
        if not spec.neural:
            return "other"
        return "children" if spec.age == "child" else {"female": "women", "male": "men"}[spec.sex]

    return {key: [spec.name for spec in named if group(spec) == key] for key in ("women", "men", "children", "other")}


def test_info_sends_the_groups_in_order_and_a_sample_line_for_every_voice(client):
    info = client.get("/api/info").json()
    groups = info["voice_groups"]
    assert [group["title"] for group in groups] == TITLES
    expected = _expected_groups()
    assert {group["key"]: group["voices"] for group in groups} == expected
    assert "zm_yunjian" in expected["men"] and expected["children"] == ["zm_yunxia"]
    assert expected["other"] == ["espeak"] and expected["women"][0] == "neural"
    assert sorted(name for group in groups for name in group["voices"]) == sorted(info["voices"])
    samples = info["voice_samples"]
    assert set(samples) == set(info["voices"])
    assert samples["zm_yunjian"] == "你好，我是男声。" and samples["zf_xiaobei"] == "你好，我是女声。"
    assert samples["zm_yunxia"] == "你好，我是男孩的声音。" and "机器" in samples["espeak"]
    assert info["voice_labels"]["zm_yunjian"] == "zm_yunjian: man, commercial use ok"
    assert info["voice_labels"]["neural"] == "neural: woman, not for commercial use"


@pytest.mark.slow
def test_the_chooser_shows_the_groups_and_the_sample_is_said_on_the_face(open_page, server, astronaut_png):
    pytest.importorskip("playwright.sync_api")
    url, app = server
    with open_page(url) as page:
        shown = page.evaluate("""() => Array.from(document.querySelectorAll('#voice optgroup')).map((g) => ({
            title: g.label, voices: Array.from(g.querySelectorAll('option')).map((o) => [o.value, o.textContent])}))""")
        assert [group["title"] for group in shown] == TITLES
        expected = _expected_groups()
        assert [[name for name, _label in group["voices"]] for group in shown] == list(expected.values())
        labels = dict(option for group in shown for option in group["voices"])
        assert labels["zm_yunjian"] == "zm_yunjian: man, commercial use ok"
        assert labels["zm_yunxia"] == "zm_yunxia: boy, commercial use ok"
        assert page.eval_on_selector("#voice", "(e) => e.value") == pipeline.Settings().voice, "the default chosen"

        page.set_input_files("#file", str(astronaut_png))
        page.wait_for_function("() => window.imagetalk.idle !== null && window.imagetalk.frames > 3", timeout=60000)
        page.fill("#text", "八百標兵")
        page.select_option("#voice", "espeak")
        page.click("#voice-sample")
        page.wait_for_function("() => { const u = window.imagetalk.utt; return u && u.done && u.playing; }",
                               timeout=30000)
        key = page.evaluate("() => window.imagetalk.utt.key")
        session = app.state.imagetalk.sessions.get(page.evaluate("() => window.imagetalk.sid"))
        # The server keeps the utterance once its stream has ended, which the page may see a moment before.
        deadline = time.monotonic() + 10
        while key not in session.utterances and time.monotonic() < deadline:
            time.sleep(0.05)
        speech = session.utterances[key].speech
        assert speech.voice == "espeak"
        said = "".join(item.text for item in speech.items if isinstance(item, Syllable))
        assert said == "你好我是机器合成的声音"
        assert page.input_value("#text") == "八百標兵", "the sample leaves the text box alone"
