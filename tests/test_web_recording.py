"""The user's own recording spoken on the web page (``POST /api/s/{id}/speak/recording``, issue 20): the
stream carries the recording's own samples and its syllables, bad uploads are one line and leave nothing.
Real voices throughout: the recording is our neural voice, whose syllable starts are exact."""

from __future__ import annotations

import base64
import io
import json
import tempfile
import time
import wave
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("fastapi")
pytest.importorskip("httpx")
pytest.importorskip("multipart")

from imagetalk import pipeline  # noqa: E402
from imagetalk.types import Syllable  # noqa: E402
from imagetalk.web.state import WebSettings  # noqa: E402

TEXT = "今天天氣很好，我們一起去公園散步吧。"
LEAD_S, TAIL_S = WebSettings().lead_s, WebSettings().tail_s


def wav_bytes(samples: np.ndarray, rate: int) -> bytes:
    """16-bit mono WAV, as a phone or a sound editor saves it."""
    out = io.BytesIO()
    with wave.open(out, "wb") as wav:
        wav.setnchannels(1)
        wav.setsampwidth(2)
        wav.setframerate(rate)
        wav.writeframes((np.clip(samples, -1, 1) * 32767).astype("<i2").tobytes())
    return out.getvalue()


@pytest.fixture(scope="module")
def spoken():
    """Our neural voice reading TEXT: the recording, and its exact syllable starts."""
    return pipeline.speak(TEXT, "neural")


@pytest.fixture(scope="module")
def recording(spoken) -> bytes:
    return wav_bytes(spoken.audio, spoken.sample_rate)


@pytest.fixture(scope="module")
def sid(client, png_bytes) -> str:
    return client.post("/api/face", files={"file": ("a.png", png_bytes)}).json()["session"]


@pytest.fixture()
def temporary(tmp_path, monkeypatch) -> Path:
    """The server's temporary folder for this test alone, to see that nothing is left in it."""
    folder = tmp_path / "server-tmp"
    folder.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(folder))
    return folder


def _post(client, sid: str, data: bytes, name: str = "talk.wav", **request):
    return client.post(f"/api/s/{sid}/speak/recording", files={"file": (name, data, "audio/wav")},
                       data={"request": json.dumps(request)})


def _lines(response) -> list[dict]:
    assert response.status_code == 200, response.text
    assert response.headers["content-type"].startswith("application/x-ndjson")
    return [json.loads(line) for line in response.text.splitlines() if line.strip()]


def _pcm(data: bytes) -> np.ndarray:
    with wave.open(io.BytesIO(data)) as audio:
        return np.frombuffer(audio.readframes(audio.getnframes()), "<i2")


def test_the_stream_is_the_recordings_own_samples_with_its_syllables_found(client, sid, spoken, recording,
                                                                            temporary):
    lines = _lines(_post(client, sid, recording, text=TEXT, voice="espeak", emotion="happy"))
    parts = [line for line in lines if line["type"] == "part"]
    first, last = parts[0], parts[-1]
    assert first["recording"]["match"] >= 0.5 and first["recording"]["heard"] is None
    assert first["voice"] == "recording:talk.wav" and first["sample_rate"] == spoken.sample_rate
    # The sound, part after part: the lead's silence, the recording sample for sample, the tail's silence.
    audio = np.concatenate([_pcm(base64.b64decode(part["audio"])) for part in parts])
    lead = round(first["lead_s"] * spoken.sample_rate)
    expected = _pcm(recording)
    # Within one 16-bit step: the decoder reads the WAV as n / 32768, the page's WAV writes x * 32767.
    assert np.abs(audio[lead:lead + len(expected)].astype(np.int32) - expected).max() <= 1
    assert not audio[:lead].any() and not audio[lead + len(expected):].any()
    assert len(audio) == lead + len(expected) + round(TAIL_S * spoken.sample_rate)
    assert last["last"] and last["duration"] == pytest.approx(len(audio) / spoken.sample_rate)
    # Every syllable found, near where the voice said it (espeak reads the transcript: tens of ms).
    truth = np.array([span[0] for item, span in zip(spoken.items, spoken.spans_s, strict=True)
                      if isinstance(item, Syllable)]) + first["lead_s"]
    starts = np.array([syllable["start"] for syllable in last["syllables"]])
    assert len(starts) == len(truth) == 16
    assert np.median(np.abs(starts - truth)) < 0.1, np.abs(starts - truth)
    # The frames cover the whole sound, and it is kept for the MP4 like any utterance.
    assert max(line["frames"] for line in lines) == int(np.ceil(last["duration"] * 30 - 1e-9))
    session = client.app.state.imagetalk.sessions.get(sid)
    assert session.utterances[first["utt"]].speech.voice == "recording:talk.wav"
    assert not any(temporary.iterdir()), "the upload's temporary folder is gone"


def test_bad_uploads_are_one_line_and_leave_no_file(client, sid, spoken, recording, temporary):
    silent = wav_bytes(np.zeros(16000), 16000)
    cases = {
        "unreadable": (b"this is not a sound at all" * 10, TEXT, 400, "cannot read 'talk.wav' as a recording"),
        "silent": (silent, TEXT, 400, "recording 'talk.wav' is silent"),
        "mismatch": (recording, "你好", 400, "the transcript does not match"),
        "empty": (b"", TEXT, 400, "the recording is empty"),
        "too big": (b"\0" * (WebSettings().max_upload_bytes + 1), TEXT, 413, "larger than 20 MB"),
    }
    for case, (data, text, status, words) in cases.items():
        response = _post(client, sid, data, text=text, voice="espeak")
        assert response.status_code == status, (case, response.text)
        message = response.json()["error"]
        assert words in message and "\n" not in message and "--text" not in message, (case, message)
        assert str(temporary) not in message and "imagetalk-web-" not in message, (case, message)
    assert "the text box" in _post(client, sid, recording, text="你好").json()["error"]
    bad = _post(client, sid, recording, text=TEXT, emotion="furious")
    assert bad.status_code == 400 and "furious" in bad.json()["error"]
    assert _post(client, sid, recording, text=TEXT, rate=99).status_code == 422
    assert not any(temporary.iterdir()), "no upload is left behind"


def test_a_recording_longer_than_the_web_limit_is_refused(png_bytes, temporary):
    from fastapi.testclient import TestClient

    from imagetalk.web.app import create_app

    tone = 0.3 * np.sin(np.arange(8000 * 90) * 2 * np.pi * 220 / 8000)
    with TestClient(create_app(settings=WebSettings(max_recording_s=60.0))) as short:
        face = short.post("/api/face", files={"file": ("a.png", png_bytes)}).json()["session"]
        response = _post(short, face, wav_bytes(tone, 8000), name="long.wav", text=TEXT)
    assert response.status_code == 400
    assert response.json()["error"].startswith("recording 'long.wav' lasts 1.5 minutes, more than the 1 allowed")
    assert not any(temporary.iterdir())


def _drop(page, data: bytes, name: str, kind: str) -> None:
    """Drop a file on the page as a user drags one from the desktop (a real DataTransfer in a drop event)."""
    page.evaluate("""([b64, name, kind]) => {
        const bytes = Uint8Array.from(atob(b64), (c) => c.charCodeAt(0));
        const transfer = new DataTransfer();
        transfer.items.add(new File([bytes], name, { type: kind }));
        document.getElementById("drop").dispatchEvent(new DragEvent("drop", { dataTransfer: transfer, bubbles: true }));
    }""", [base64.b64encode(data).decode(), name, kind])


@pytest.mark.slow
def test_a_dropped_recording_is_heard_played_and_spoken_by_the_face(open_page, server, astronaut_png, recording,
                                                                   spoken, tmp_path):
    from web_pages import mouth_pixels

    url, app = server
    with open_page(url) as page:
        page.set_input_files("#file", str(astronaut_png))
        page.wait_for_function("() => window.imagetalk.idle !== null && window.imagetalk.frames > 3", timeout=60000)
        page.uncheck("#blink")
        for name in ("jitter", "head"):
            page.eval_on_selector(f"#{name}", "(e) => { e.value = '0'; e.dispatchEvent(new Event('change')); }")
        # A bad file first, chosen with the button: one line on the page, and the face goes on.
        broken = tmp_path / "broken.wav"
        broken.write_bytes(b"not a sound" * 20)
        page.set_input_files("#audio-file", str(broken))
        page.wait_for_selector("#error:not([hidden])")
        assert page.text_content("#error").startswith("cannot read 'broken.wav' as a recording")
        # No transcript ("the text is what it says" unticked): the server hears it, then aligns it.
        assert not page.is_checked("#use-transcript")
        _drop(page, recording, "mine.wav", "audio/wav")
        page.wait_for_function("() => window.imagetalk.speaking", timeout=60000)
        assert page.is_hidden("#error")
        samples = []
        for _ in range(8):
            samples.append(mouth_pixels(page))
            time.sleep(0.12)
        changes = [np.abs(a - b).mean() for a, b in zip(samples, samples[1:], strict=False)]
        assert max(changes) > 3.0, f"the mouth region should change while the recording plays: {changes}"
        page.wait_for_function("() => { const u = window.imagetalk.utt; return u.done && !u.active; }",
                               timeout=30000)
        utt = page.evaluate("""() => { const u = window.imagetalk.utt;
            return {duration: u.duration, time: u.time, voice: u.voice, key: u.key,
                    samples: u.segments.reduce((n, s) => n + s.samples, 0)}; }""")
        assert utt["voice"] == "recording:mine.wav"
        assert utt["time"] == pytest.approx(utt["duration"], abs=1e-6), "the pose followed the sound to its end"
        speech = app.state.imagetalk.sessions.get(page.evaluate("() => window.imagetalk.sid")).utterances[utt["key"]]
        assert utt["samples"] == len(speech.speech.audio) > len(spoken.audio), "the lead, the recording, the tail"
        # The words heard are in the text box, ticked as the transcript, to correct and send again.
        heard = page.input_value("#text")
        assert len(heard) >= 12 and page.is_checked("#use-transcript"), heard
        assert heard in page.text_content("#recording-note")
        # Sent again with the words (corrected or not) as its transcript: aligned, no longer heard.
        page.click("#respeak")
        page.wait_for_function(f"() => {{ const u = window.imagetalk.utt; return u.key && u.key !== {utt['key']!r} "
                               "&& u.done; }", timeout=30000)
        assert "the transcript matches the recording" in page.text_content("#recording-note")
        assert page.is_hidden("#error")
