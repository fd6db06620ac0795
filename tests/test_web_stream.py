"""Speech streamed part by part (``POST /api/s/{id}/speak``): the protocol, and that the parts add up
to exactly the whole sentence animated in one go. Real voices throughout; the timing test runs a real server."""

from __future__ import annotations

import base64
import io
import json
import statistics
import time
import wave

import numpy as np
import pytest

pytest.importorskip("fastapi")
httpx = pytest.importorskip("httpx")
pytest.importorskip("multipart")


from imagetalk import pipeline  # noqa: E402
from imagetalk.face.mask import load_talk_mask  # noqa: E402
from imagetalk.speech import join_speech  # noqa: E402
from imagetalk.types import Speech  # noqa: E402
from imagetalk.web.app import create_app, warm_up  # noqa: E402
from imagetalk.web.codec import decode_stream, encode_stream  # noqa: E402
from imagetalk.web.state import WebSettings  # noqa: E402

MASK = load_talk_mask()
CLAUSES = "你好，我是孫中山。歡迎來到台灣。"
LEAD_S, TAIL_S = WebSettings().lead_s, WebSettings().tail_s


@pytest.fixture(scope="module")
def sid(client, png_bytes) -> str:
    return client.post("/api/face", files={"file": ("a.png", png_bytes)}).json()["session"]


def _lines(response) -> list[dict]:
    """All the lines of a streamed answer."""
    assert response.status_code == 200, response.text
    assert response.headers["content-type"].startswith("application/x-ndjson")
    return [json.loads(line) for line in response.text.splitlines() if line.strip()]


def _parts(lines: list[dict]) -> list[dict]:
    """The parts (with sound); the second line holds the rest of the first part's frames."""
    assert lines[0]["type"] == "part" and lines[0]["frames"] == 12, "the first part carries its first 0.4 s"
    assert lines[1]["type"] == "frames" and lines[1]["from_frame"] == 12
    assert all(line["type"] == "part" for line in lines[2:])
    return [line for line in lines if line["type"] == "part"]


def _pcm(message: dict) -> tuple[int, np.ndarray]:
    with wave.open(io.BytesIO(base64.b64decode(message["audio"]))) as audio:
        return audio.getframerate(), np.frombuffer(audio.readframes(audio.getnframes()), "<i2")


def _assemble(messages: list[dict]) -> np.ndarray:
    """The frames as the page holds them at the end: each part overwrites from its first frame on."""
    frames = np.zeros((0, len(MASK.vertices), 2))
    for message in messages:
        chunk = decode_stream(base64.b64decode(message["stream"]))[1] if message["stream"] else frames[:0]
        assert message["from_frame"] <= len(frames), "a part may not leave a hole in the stream"
        frames = np.concatenate([frames[:message["from_frame"]], chunk])
        assert len(frames) == message["frames"]
    return frames


def _whole_frames(session, speech: Speech, timeline) -> np.ndarray:
    """The vertex stream of the whole utterance in one go, as the pipeline makes it."""
    video = pipeline.Video(session.face, speech, timeline, 30)
    return decode_stream(encode_stream(list(pipeline.offsets(video, session.view)), 30))[1]


@pytest.mark.parametrize("settings", [{"jitter": 1.0}, {"emotion": "happy", "strength": 0.8, "head": 2.0,
                                                        "coarticulation": "neutral"}])
def test_parts_add_up_to_exactly_the_whole_utterance(client, sid, settings):
    lines = _lines(client.post(f"/api/s/{sid}/speak", json={"text": CLAUSES, "voice": "espeak", **settings}))
    messages = _parts(lines)
    voiced = list(pipeline.speak_stream(CLAUSES, "espeak"))  # the same voice, clause by clause
    assert len(voiced) >= 3 and len(messages) == len(voiced) + 1, "one part per clause, then the silent tail"
    assert [m["index"] for m in messages] == list(range(len(messages)))
    assert [m["last"] for m in messages] == [False] * (len(messages) - 1) + [True]
    assert len({m["utt"] for m in messages}) == 1
    # The sound: back to back, the lead silence first and the tail last, each part the voice's own piece.
    rate = voiced[0].sample_rate
    # The lead: what the first syllable's mouth needs before its sound (espeak varies by a few ms).
    assert 0.0 < messages[0]["lead_s"] == pytest.approx(pipeline.lead_for(voiced[0], most_s=LEAD_S), abs=0.01)
    lead, tail = round(messages[0]["lead_s"] * rate), round(TAIL_S * rate)
    position = 0
    pieces = []
    for message in messages:
        assert message["start_sample"] == position and message["sample_rate"] == rate
        wav_rate, samples = _pcm(message)
        assert wav_rate == rate and len(samples) == message["samples"]
        pieces.append(samples)
        position += len(samples)
    # (espeak's length varies by a few milliseconds from run to run, so lengths are compared loosely.)
    expected = [lead + len(voiced[0].audio), *(len(v.audio) for v in voiced[1:]), tail]
    assert np.allclose([len(p) for p in pieces], expected, atol=0.02 * rate)
    assert len(pieces[-1]) == tail
    sound = np.concatenate(pieces)
    assert not sound[:lead].any() and not sound[-tail:].any() and np.abs(sound[lead:]).max() > 3000
    assert messages[-1]["duration"] == pytest.approx(position / rate, abs=1e-9)
    # What is kept for the MP4 is that very sound, and the syllables of the text.
    session = client.app.state.imagetalk.sessions.get(sid)
    kept = session.utterances[messages[0]["utt"]]
    assert np.array_equal(np.round(np.clip(kept.speech.audio, -1, 1) * 32767).astype("<i2"), sound)
    assert kept.speech.items == tuple(i for v in voiced for i in v.items)
    # The motion: the whole utterance's timeline (blinks, head, emotion), equal to one animate() of it all.
    assert kept.timeline == pipeline.animate(kept.speech, kept.settings, kept.timeline.seed)
    frames = _assemble(lines)
    whole = _whole_frames(session, kept.speech, kept.timeline)
    assert frames.shape == whole.shape
    assert np.array_equal(frames, whole), "the streamed frames are those of the whole sentence"
    # Only the last moments of a part change when the next arrives: few frames are sent twice.
    assert all(m["from_frame"] > 0 for m in lines[1:])
    resent = sum(prev["frames"] - m["from_frame"] for prev, m in zip(lines, lines[1:], strict=False))
    # (A part's end rests on the picture; once the next part comes, that end is a relaxed pause instead.)
    # Measured 30 % (48 of 160) in the whole suite, where the voice makes its parts at another pace and the
    # batching of parts follows the pace; each part re-sends only its last moments.
    assert resent < 0.35 * len(frames), resent
    if settings.get("emotion"):
        assert kept.timeline.emotions and kept.timeline.emotions[0].name == "happy"
        assert kept.timeline.emotions[-1].end_s > kept.speech.duration_s
    assert kept.timeline.blinks_s, "blinks belong to the whole utterance"


def test_streamed_utterance_downloads_and_whole_mode_sends_one_part(client, sid):
    messages = _lines(client.post(f"/api/s/{sid}/speak", json={"text": "你好", "voice": "espeak"}))
    video = client.post(f"/api/s/{sid}/video", json={"utt": messages[0]["utt"]})
    assert video.status_code == 200 and video.content[4:8] == b"ftyp"
    lines = _lines(client.post(f"/api/s/{sid}/speak", json={"text": CLAUSES, "voice": "espeak",
                                                                    "whole": True}))
    whole = _parts(lines)
    assert len(whole) == 2 and whole[1]["samples"] == round(TAIL_S * whole[1]["sample_rate"])
    session = client.app.state.imagetalk.sessions.get(sid)
    kept = session.utterances[whole[0]["utt"]]
    raw = pipeline.speak(CLAUSES, "espeak")
    assert len(kept.speech.audio) == pytest.approx(len(pipeline.pad_speech(raw, pipeline.lead_for(raw), TAIL_S).audio),
                                                   abs=0.02 * raw.sample_rate)  # espeak varies a little
    assert len(kept.speech.items) == len(raw.items)
    assert np.array_equal(_assemble(lines), _whole_frames(session, kept.speech, kept.timeline))
    assert client.get("/api/info").json()["sample_rates"]["espeak"] == raw.sample_rate


def test_one_speak_route_whole_and_streamed_give_the_same_frames(client, sid, monkeypatch):
    # One run of the voice, replayed to both modes, and one seed: then only the way of sending differs.
    pieces = list(pipeline.speak_stream(CLAUSES, "espeak"))
    monkeypatch.setattr(pipeline, "speak_stream", lambda text, voice, rate=1.0: iter(pieces))
    monkeypatch.setattr(pipeline, "speak", lambda text, voice, rate=1.0: join_speech(pieces))
    monkeypatch.setattr(client.app.state.imagetalk, "seed", lambda: 1234)
    body = {"text": CLAUSES, "voice": "espeak", "emotion": "happy", "fresh": True}
    streamed = _lines(client.post(f"/api/s/{sid}/speak", json=body))
    whole = _lines(client.post(f"/api/s/{sid}/speak", json={**body, "whole": True}))
    assert len(_parts(whole)) == 2 < len(_parts(streamed)), "one part and the tail, against one per clause"
    assert np.array_equal(_assemble(whole), _assemble(streamed))
    sound = [np.concatenate([_pcm(m)[1] for m in _parts(lines)]) for lines in (whole, streamed)]
    assert np.array_equal(*sound)
    assert whole[-1]["syllables"] == streamed[-1]["syllables"] and whole[-1]["duration"] == streamed[-1]["duration"]
    session = client.app.state.imagetalk.sessions.get(sid)
    kept = session.utterances[whole[0]["utt"]]
    assert kept.timeline.seed == 1234
    assert np.array_equal(_assemble(whole), _whole_frames(session, kept.speech, kept.timeline))
    # There is no other route to speak.
    assert client.post(f"/api/s/{sid}/speak/stream", json=body).status_code == 404


@pytest.mark.parametrize("body, status, words", [
    ({"text": "   ", "voice": "espeak"}, 400, "text"),
    ({"text": "字" * 2001, "voice": "espeak"}, 422, "text"),
    ({"text": "你好", "voice": "espeak", "emotion": "bored"}, 400, "emotion"),
    ({"text": "你好", "voice": "espeak", "whole": "perhaps"}, 422, "whole"),
    ({"text": "★☺♪", "voice": "espeak"}, 400, ""),
])
def test_errors_before_the_first_part_are_one_line_json(client, sid, body, status, words):
    response = client.post(f"/api/s/{sid}/speak", json=body)
    assert response.status_code == status, response.text
    message = response.json()["error"]
    assert words in message and "\n" not in message
    gone = client.post("/api/s/nobody/speak", json={"text": "你好", "voice": "espeak"})
    assert gone.status_code == 404 and "choose the image again" in gone.json()["error"]


def test_a_long_text_is_merged_into_fewer_parts_once_the_page_has_plenty_to_play(client, sid):
    text = "我們明天一起去公園玩，好不好？" * 40
    lines = _lines(client.post(f"/api/s/{sid}/speak", json={"text": text, "voice": "espeak",
                                                                    "jitter": 0.0, "head": 0.0}))
    messages = _parts(lines)
    clauses = len(list(pipeline.speak_stream(text, "espeak")))
    assert 2 <= len(messages) < clauses / 2, (len(messages), clauses)
    session = client.app.state.imagetalk.sessions.get(sid)
    kept = session.utterances[messages[0]["utt"]]
    assert sum(m["samples"] for m in messages) == len(kept.speech.audio)
    assert np.array_equal(_assemble(lines), _whole_frames(session, kept.speech, kept.timeline))


def test_first_change_is_where_the_pose_first_differs(astronaut):
    face = pipeline.fit_face(astronaut)
    view = pipeline.FaceView.of(face)
    settings = pipeline.Settings(emotions=(("sad", 0.6),))
    voiced = list(pipeline.speak_stream(CLAUSES, "espeak"))

    old = pipeline.animate(pipeline.pad_speech(join_speech(voiced[:1]), LEAD_S, 0.0), settings, 9)
    new = pipeline.animate(pipeline.pad_speech(join_speech(voiced[:2]), LEAD_S, 0.0), settings, 9)
    changed = pipeline.first_change_s(old, new)
    assert 0.0 < changed < old.duration_s
    times = np.arange(0.0, old.duration_s, 1 / 120)
    differs = [t for t in times if np.abs(view.pose(old, t) - view.pose(new, t)).max() > 0]
    assert differs, "the next clause changes the end of the first one"
    assert changed <= differs[0], "conservative: never later than the first real change"
    assert differs[0] - changed < 0.5, "and not needlessly early"
    assert pipeline.first_change_s(old, old) == old.duration_s


# ---------------------------------------------------------------------------------------- a real server


@pytest.fixture(scope="module")
def live_server(serving):
    try:
        pipeline.speak("你好", "neural")
    except Exception as error:  # noqa: BLE001 - no models (no network): nothing to time
        pytest.skip(f"the neural voice is not available: {error}")
    app = create_app()
    warm_up(app)
    with serving(app) as url:
        yield url


@pytest.mark.slow
def test_the_first_part_arrives_long_before_the_whole_sentence(live_server, png_bytes):
    with httpx.Client(base_url=live_server, timeout=60) as http:
        session = http.post("/api/face", files={"file": ("a.png", png_bytes)}).json()["session"]

        def timed(whole: bool) -> tuple[float, float, int]:
            started = time.perf_counter()
            first = None
            count = 0
            body = {"text": CLAUSES, "voice": "neural", "whole": whole}
            with http.stream("POST", f"/api/s/{session}/speak", json=body) as response:
                assert response.status_code == 200
                for line in response.iter_lines():
                    if line.strip() and json.loads(line)["type"] == "part":
                        count += 1
                        first = first or time.perf_counter() - started
            return first, time.perf_counter() - started, count

        streamed, whole = [], []
        for _ in range(3):
            streamed.append(timed(False))
            whole.append(timed(True))
    assert all(count >= 3 for _, _, count in streamed), "several parts, then the tail"
    assert all(count == 2 for _, _, count in whole)
    first = statistics.median(f for f, _, _ in streamed)
    assert first < 0.6 * statistics.median(end for _, end, _ in streamed), streamed
    assert first < 0.6 * statistics.median(f for f, _, _ in whole), (streamed, whole)


# ----------------------------------------------------------------------------- prepared while typing


def test_a_prepared_first_part_is_used_once_and_the_utterance_is_still_whole(client, sid):
    body = {"text": CLAUSES, "voice": "espeak", "jitter": 0.5}
    assert client.post(f"/api/s/{sid}/speak/prepare", json=body).status_code == 204
    lines = _lines(client.post(f"/api/s/{sid}/speak", json=body))
    assert lines[0].get("prepared") is True and lines[0]["server_ms"] < 50
    messages = _parts(lines)
    assert messages[-1]["last"] and sum(m["samples"] for m in messages) == messages[-1]["start_sample"] + \
        messages[-1]["samples"]
    session = client.app.state.imagetalk.sessions.get(sid)
    kept = session.utterances[messages[0]["utt"]]
    assert np.array_equal(_assemble(lines), _whole_frames(session, kept.speech, kept.timeline))
    # Used once: the same request again is made afresh.
    again = _lines(client.post(f"/api/s/{sid}/speak", json=body))
    assert "prepared" not in again[0]


@pytest.mark.parametrize("change", ["other text", "other settings", "fresh", "mask edited", "expression saved"])
def test_a_prepared_first_part_is_not_used_for_anything_else(client, sid, change):
    body = {"text": "你好", "voice": "espeak"}
    assert client.post(f"/api/s/{sid}/speak/prepare", json=body).status_code == 204
    if change == "other text":
        body = {**body, "text": "您好"}
    elif change == "other settings":
        body = {**body, "emotion": "happy"}
    elif change == "fresh":
        body = {**body, "fresh": True}
    elif change == "mask edited":
        mask = client.get(f"/api/s/{sid}/mask").json()
        box = mask["box"]
        moved = client.post(f"/api/s/{sid}/mask/box", json={"x": box[0] + 2, "y": box[1], "w": box[2], "h": box[3],
                                                              "commit": True})
        assert moved.status_code == 200, moved.text
    else:
        pose = client.get(f"/api/s/{sid}/expression/open").json()["vertices"]
        saved = client.post(f"/api/s/{sid}/expression/open", json={"vertices": pose})
        assert saved.status_code == 200, saved.text
    lines = _lines(client.post(f"/api/s/{sid}/speak", json=body))
    assert "prepared" not in lines[0]
    if change in ("mask edited", "expression saved"):  # put the session back as it was
        client.post(f"/api/s/{sid}/mask/reset")
        client.delete(f"/api/s/{sid}/expression/open")


def test_preparing_refuses_what_speaking_refuses(client, sid):
    assert client.post(f"/api/s/{sid}/speak/prepare", json={"text": "  "}).status_code == 400
    assert client.post(f"/api/s/{sid}/speak/prepare", json={"text": "你好", "rate": 9}).status_code == 422
    assert client.post("/api/s/nobody/speak/prepare", json={"text": "你好"}).status_code == 404
    # Text the voice cannot say is not an error until Speak, which shows it.
    assert client.post(f"/api/s/{sid}/speak/prepare", json={"text": "★☺", "voice": "espeak"}).status_code == 204
    refused = client.post(f"/api/s/{sid}/speak", json={"text": "★☺", "voice": "espeak"})
    assert refused.status_code == 400 and "Chinese" in refused.json()["error"]


def test_one_first_part_at_a_time_is_made_per_face(client, sid):
    from imagetalk.web.models import SpeakRequest
    from imagetalk.web.sessions import Prepared

    session = client.app.state.imagetalk.sessions.get(sid)
    busy = Prepared(SpeakRequest(text="你好"), session.face, {})  # made by another request, not ready yet
    session.prepared = busy
    refused = client.post(f"/api/s/{sid}/speak/prepare", json={"text": "您好", "voice": "espeak"})
    assert refused.status_code == 429 and "already being made" in refused.json()["error"]
    busy.ready.set()  # done: the next is taken
    assert client.post(f"/api/s/{sid}/speak/prepare", json={"text": "您好", "voice": "espeak"}).status_code == 204


def test_version_3_streams_carry_the_gaze_and_older_versions_still_read():
    from imagetalk.web.codec import GAZE_STEP, TONGUE_STEP, decode_gaze, decode_tongue

    frames = np.cumsum(np.random.default_rng(4).normal(0, 0.7, (30, len(MASK.vertices), 2)), axis=0)
    tongue = np.clip(np.sin(np.linspace(0, 6, 30)), 0, 1)
    gaze = np.column_stack([np.linspace(-20, 20, 30), np.linspace(12, -12, 30)])
    data = encode_stream(frames, 30, tongue=tongue, gaze=gaze)
    assert data[4] == 3 and data[5] == 1, "a glance fits one-byte differences"
    assert np.abs(decode_gaze(data) - gaze).max() <= GAZE_STEP / 2 + 1e-9
    assert np.abs(decode_tongue(data) - tongue).max() <= TONGUE_STEP / 2 + 1e-9
    two, one = encode_stream(frames, 30, tongue=tongue), encode_stream(frames, 30)
    assert np.array_equal(decode_stream(data)[1], decode_stream(two)[1])
    assert np.array_equal(decode_stream(data)[1], decode_stream(one)[1])
    assert not decode_gaze(two).any() and not decode_gaze(one).any() and decode_gaze(one).shape == (30, 2)
    # The gaze without a tongue: the tongue lies low.
    assert not decode_tongue(encode_stream(frames, 30, gaze=gaze)).any()


def test_version_4_streams_carry_the_head_s_turn_and_older_versions_still_read():
    from imagetalk.web.codec import GAZE_STEP, HEAD_STEP, TONGUE_STEP, decode_gaze, decode_head, decode_tongue

    frames = np.cumsum(np.random.default_rng(5).normal(0, 0.7, (30, len(MASK.vertices), 2)), axis=0)
    tongue = np.clip(np.sin(np.linspace(0, 6, 30)), 0, 1)
    gaze = np.column_stack([np.linspace(-20, 20, 30), np.linspace(12, -12, 30)])
    head = np.column_stack([6.0 * np.sin(np.linspace(0, 3, 30)), np.linspace(-4, 4, 30)])
    data = encode_stream(frames, 30, tongue=tongue, gaze=gaze, head=head)
    assert data[4] == 4 and data[5] == 1, "a head's motion fits one-byte differences"
    assert np.abs(decode_head(data) - head).max() <= HEAD_STEP / 2 + 1e-9
    assert np.abs(decode_gaze(data) - gaze).max() <= GAZE_STEP / 2 + 1e-9
    assert np.abs(decode_tongue(data) - tongue).max() <= TONGUE_STEP / 2 + 1e-9
    three = encode_stream(frames, 30, tongue=tongue, gaze=gaze)
    assert three[4] == 3 and np.array_equal(decode_stream(data)[1], decode_stream(three)[1])
    assert np.array_equal(decode_gaze(three), decode_gaze(data))
    for old in (three, encode_stream(frames, 30, tongue=tongue), encode_stream(frames, 30)):
        assert decode_head(old).shape == (30, 2) and not decode_head(old).any()
    # The head alone: the tongue lies low and the eyes look ahead.
    alone = encode_stream(frames, 30, head=head)
    assert alone[4] == 4 and not decode_tongue(alone).any() and not decode_gaze(alone).any()
    assert np.abs(decode_head(alone) - head).max() <= HEAD_STEP / 2 + 1e-9


def test_streamed_parts_carry_the_head_s_turn_the_video_orders_by(client, sid):
    from imagetalk.web.codec import HEAD_STEP, decode_head

    lines = _lines(client.post(f"/api/s/{sid}/speak", json={"text": "你好。歡迎。", "voice": "espeak", "head": 2.0}))
    session = client.app.state.imagetalk.sessions.get(sid)
    kept = session.utterances[lines[0]["utt"]]
    head = np.zeros((0, 2))
    for message in lines:  # each overwrites from its first frame on, as the page places them
        chunk = decode_head(base64.b64decode(message["stream"])) if message["stream"] else head[:0]
        head = np.concatenate([head[:message["from_frame"]], chunk])
    expected = np.array([session.view.head_turn(kept.timeline, i / 30) for i in range(len(head))])
    assert np.abs(expected).max() > 1.0, "the head turns while speaking"
    assert np.abs(head - expected).max() <= HEAD_STEP / 2 + 1e-6
    mask = client.get(f"/api/s/{sid}/mask").json()["head"]
    assert len(mask["depth"]) == len(mask["weight"]) == len(MASK.vertices) and len(mask["pivot"]) == 3
    assert mask["back"] >= max(mask["depth"])


def test_streamed_parts_carry_the_gaze_the_video_uses(client, sid):
    from imagetalk.web.codec import GAZE_STEP, decode_gaze

    lines = _lines(client.post(f"/api/s/{sid}/speak", json={"text": "你好。歡迎。", "voice": "espeak",
                                                                    "whole": True}))
    session = client.app.state.imagetalk.sessions.get(sid)
    kept = session.utterances[lines[0]["utt"]]
    gaze = np.zeros((0, 2))
    for message in lines:  # each overwrites from its first frame on, as the page places them
        chunk = decode_gaze(base64.b64decode(message["stream"])) if message["stream"] else gaze[:0]
        gaze = np.concatenate([gaze[:message["from_frame"]], chunk])
    expected = np.array([session.view.gaze(kept.timeline, i / 30) for i in range(len(gaze))])
    assert kept.timeline.gaze and np.abs(expected).max() > 1.0, "the eyes move while speaking"
    assert np.abs(gaze - expected).max() <= GAZE_STEP / 2 + 1e-6
