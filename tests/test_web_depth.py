"""The page's WebGL depth test against the video's depth order: where the turned face's triangles overlap, the
nearer shows on the page as in the video, and frames without an overlap stay the video's."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("fastapi")
pytest.importorskip("uvicorn")
pytest.importorskip("playwright.sync_api")

from web_pages import page_view  # noqa: E402

from imagetalk import pipeline  # noqa: E402
from imagetalk.types import HeadKey, MouthKey, Timeline  # noqa: E402

pytestmark = pytest.mark.slow

PHOTO = Path(__file__).resolve().parent / "data" / "photos" / "open_mouth_obama.jpg"
MASK = pipeline.load_talk_mask()
YAW, PITCH = 10.0, 3.0


def _turned() -> Timeline:
    head = (HeadKey(0.0, YAW, PITCH, 0.0), HeadKey(0.05, YAW, PITCH, 0.0))
    return Timeline(1.0, (MouthKey(0.0, "rest"), MouthKey(1.0, "rest")), head=head)


def _page_frame(page, view, vertices, head) -> np.ndarray:
    """The page's whole frame of ``vertices`` with the depth turned by ``head`` ([yaw, pitch], None: no depth)."""
    width, height = view.size_px
    got = page.evaluate("([v, b, h]) => window.imagetalk.drawPose(v, 0, b, false, [0, 0], true, h)",
                        [vertices.tolist(), [0, 0, width, height], head])
    return np.asarray(got, np.float64).reshape(height, width, 3)


def test_the_page_draws_the_nearer_of_overlapping_triangles_as_the_video_does(open_page, server):
    url, app = server
    with open_page(url) as page:
        view = page_view(page, app, PHOTO, "window.imagetalk.eyesReady")
        assert page.evaluate("() => window.imagetalk.renderer.kind") == "webgl"
        timeline = _turned()
        vertices, depth = view.pose(timeline, 0.5), view.depth(timeline, 0.5)

        # Without an overlap the depth test changes nothing: the page's frame is the video's.
        plain = view.render(vertices, 0.0, (0.0, 0.0), depth).astype(np.float64)
        shown = _page_frame(page, view, vertices, [YAW, PITCH])
        level = np.abs(shown - plain).mean()
        print(f"turned, no overlap: mean {level:.3f} levels")
        assert level < 1.0

        # The nose pushed sideways over the far cheek: its triangles overlap the cheek's, and are nearer.
        forced = vertices.copy()
        nose = list(MASK.groups["nose"])
        forced[nose, 0] += 0.15 * np.ptp(vertices[list(MASK.groups["face_oval"]), 0])
        near = view.render(forced, 0.0, (0.0, 0.0), depth).astype(np.float64)
        listed = view.render(forced, 0.0, (0.0, 0.0)).astype(np.float64)
        overlap = (near != listed).any(axis=2)
        assert overlap.sum() > 200, "the forced overlap changes what the video shows"
        depth_tested = _page_frame(page, view, forced, [YAW, PITCH])[overlap]
        in_order = _page_frame(page, view, forced, None)[overlap]
        to_near, to_listed = np.abs(depth_tested - near[overlap]).mean(), np.abs(depth_tested - listed[overlap]).mean()
        print(f"overlap of {overlap.sum()} px: the page {to_near:.2f} levels from the video's nearer surface, "
              f"{to_listed:.2f} from the mask's order; without the depth test "
              f"{np.abs(in_order - near[overlap]).mean():.2f} from the nearer")
        assert to_near < 0.25 * to_listed
        assert np.abs(in_order - near[overlap]).mean() > 2 * to_near


def test_the_page_reads_the_head_from_version_4_streams_and_older_ones_still(open_page, server):
    import base64

    from imagetalk.web.codec import HEAD_STEP, encode_stream

    frames = np.random.default_rng(6).normal(0, 2, (12, len(MASK.vertices), 2))
    tongue, gaze = np.linspace(0, 1, 12), np.column_stack([np.linspace(-20, 20, 12), np.linspace(6, -6, 12)])
    head = np.column_stack([np.linspace(-10, 10, 12), np.linspace(4, -4, 12)])
    streams = [base64.b64encode(encode_stream(frames, 30, tongue=tongue, gaze=gaze, head=head)).decode(),
               base64.b64encode(encode_stream(frames, 30, tongue=tongue, gaze=gaze)).decode()]
    with open_page(server[0]) as page:
        read = page.evaluate("""async (streams) => {
            const { decodeStream, sampleGaze, sampleHead } = await import("/static/stream.js");
            const out = [];
            for (const b64 of streams) {
                const s = await decodeStream(b64);
                out.push({ head: Array.from(s.head), mid: sampleHead(s, 5.5 / 30), gaze: Array.from(s.gaze) });
            }
            return out;
        }""", streams)
    assert np.abs(np.array(read[0]["head"]).reshape(-1, 2) - head).max() <= HEAD_STEP / 2 + 1e-6
    assert read[0]["mid"] == pytest.approx([0.0, 0.0], abs=HEAD_STEP)
    assert read[0]["gaze"] == pytest.approx(read[1]["gaze"])
    assert not any(read[1]["head"]) and len(read[1]["head"]) == 24
