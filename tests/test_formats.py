"""Output formats chosen by the name (issue #15), through the real command line: what is written decodes as
the format it claims, lasts as long as the speech, and a name no format has is refused before any work."""

from __future__ import annotations

import wave
from pathlib import Path

import av
import cv2
import pytest

from imagetalk.cli import main
from imagetalk.media.formats import FORMATS, output_format

_TEXT = "你好"
_FPS = 25


def _say(face: Path, out: str, capsys, *extra: str) -> tuple[int, list[str]]:
    code = main(["say", str(face), _TEXT, "-o", out, "--voice", "espeak", "--size", "128", "--fps", str(_FPS),
                 "--quiet", *extra])
    lines = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    return code, lines


def _listing(folder: Path) -> set[str]:
    return {str(p.relative_to(folder)) for p in folder.rglob("*")}


def _decode(path: Path) -> dict:
    """Container, codecs, frame count and the two streams' durations in seconds."""
    with av.open(str(path)) as container:
        video = container.streams.video[0]
        frames = [frame for frame in container.decode(video)]
        facts = {"format": container.format.name, "video": video.codec_context.name, "frames": len(frames),
                 "size": (frames[0].width, frames[0].height), "audio": None}
        end = frames[-1]
        facts["video_s"] = float(end.pts * end.time_base) + (float(end.duration * end.time_base)
                                                             if end.duration else 1 / _FPS)
    with av.open(str(path)) as container:
        if container.streams.audio:
            sound = container.streams.audio[0]
            samples = sum(frame.samples for frame in container.decode(sound))
            facts["audio"] = sound.codec_context.name
            facts["audio_s"] = samples / sound.codec_context.sample_rate
    return facts


def _frames_of(lines: list[str]) -> int:
    """The frame count the ``wrote ...`` line reports."""
    words = lines[-1].split(", ")
    return int(next(w for w in words if " frames" in w).split()[0])


@pytest.mark.parametrize(("suffix", "container", "video", "audio"), [
    (".mp4", "mov,mp4,m4a,3gp,3g2,mj2", "h264", "aac"),
    (".mov", "mov,mp4,m4a,3gp,3g2,mj2", "h264", "aac"),
    (".mkv", "matroska,webm", "h264", "aac"),
    (".webm", "matroska,webm", "vp9", "opus"),
    (".gif", "gif", "gif", None),
])
def test_each_format_decodes_as_itself_with_sound_and_picture_together(tmp_path, astronaut_png, capsys, suffix,
                                                                        container, video, audio):
    out = tmp_path / f"talk{suffix}"
    code, lines = _say(astronaut_png, str(out), capsys)
    assert code == 0, lines
    assert lines[-1].startswith(f"wrote {out}:"), lines
    if audio is None:
        assert lines[:-1] == [f"imagetalk: {out} will have no sound: a GIF holds pictures only"], lines
    else:
        assert lines[:-1] == [], lines
    assert _listing(tmp_path) == {out.name}  # no temporary left beside it
    facts = _decode(out)
    assert (facts["format"], facts["video"], facts["audio"]) == (container, video, audio)
    n_frames = _frames_of(lines)
    assert facts["frames"] == n_frames  # 25 fps is kept, even in a GIF
    assert max(facts["size"]) == 128
    assert facts["video_s"] == pytest.approx(n_frames / _FPS, abs=0.5 / _FPS)
    if audio is not None:
        # Within one frame (AAC's last frame is padded out to 1024 samples; Opus's pre-skip is trimmed).
        assert abs(facts["audio_s"] - n_frames / _FPS) < 1 / _FPS, facts


def test_a_gif_keeps_at_most_25_frames_a_second(tmp_path, astronaut_png, capsys):
    out = tmp_path / "fast.gif"
    code, lines = _say(astronaut_png, str(out), capsys, "--fps", "50")
    assert code == 0, lines
    n_frames = _frames_of(lines)  # rendered at 50 fps ...
    facts = _decode(out)
    assert abs(facts["frames"] - n_frames / 2) <= 1  # ... every other one kept
    assert facts["video_s"] == pytest.approx(n_frames / 50, abs=1 / 25)


def test_a_name_ending_in_a_slash_is_a_folder_of_pngs_and_a_wav(tmp_path, astronaut_png, capsys):
    out = tmp_path / "frames"
    code, lines = _say(astronaut_png, f"{out}/", capsys)
    assert code == 0, lines
    assert lines == [lines[-1]] and lines[-1].startswith(f"wrote {out}/:"), lines
    n_frames = _frames_of(lines)
    names = sorted(p.name for p in out.iterdir())
    assert names == [f"frame_{i:06d}.png" for i in range(1, n_frames + 1)] + ["speech.wav"]
    assert _listing(tmp_path) == {"frames", *(f"frames/{name}" for name in names)}  # no temporary folder left
    first = cv2.imread(str(out / names[0]))
    assert first is not None and max(first.shape[:2]) == 128
    with wave.open(str(out / "speech.wav")) as sound:
        assert (sound.getnchannels(), sound.getsampwidth()) == (1, 2)
        assert abs(sound.getnframes() / sound.getframerate() - n_frames / _FPS) < 1 / _FPS
    # Said again: the old frames (and only frames) are replaced.
    (out / "frame_999999.png").write_bytes(b"old")
    code, lines = _say(astronaut_png, f"{out}/", capsys)
    assert code == 0, lines
    assert sorted(p.name for p in out.iterdir()) == names


@pytest.mark.parametrize("name", ["talk.avi", "talk.txt", "talk.mp3", "talk.png"])
def test_a_name_no_format_has_is_refused_before_any_work(tmp_path, capsys, name):
    # The face does not even exist: the name is refused first, so nothing is read, fitted or spoken.
    code, lines = _say(tmp_path / "no-such-face.png", str(tmp_path / name), capsys)
    assert code == 2
    assert lines == [f"imagetalk: cannot write {str(tmp_path / name)!r}: choose .mp4, .mov, .mkv, .webm, .gif or "
                     "a folder name ending in /"]
    assert _listing(tmp_path) == set()  # no file, not even a temporary one


def test_a_folder_of_frames_does_not_replace_other_files(tmp_path, capsys):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("keep me")
    code, lines = _say(tmp_path / "no-such-face.png", f"{out}/", capsys)
    assert code == 8 and len(lines) == 1 and "holds other files ('notes.txt')" in lines[0], lines
    assert _listing(tmp_path) == {"mine", "mine/notes.txt"}


def test_no_extension_writes_an_mp4_and_says_so(tmp_path, astronaut_png, capsys):
    out = tmp_path / "take1"
    code, lines = _say(astronaut_png, str(out), capsys)
    assert code == 0, lines
    assert lines[0] == f"imagetalk: writing {out}.mp4 (no extension given)", lines
    assert lines[-1].startswith(f"wrote {out}.mp4:")
    assert _listing(tmp_path) == {"take1.mp4"}
    assert _decode(tmp_path / "take1.mp4")["video"] == "h264"


def test_the_table_and_the_python_api_agree(tmp_path):
    assert [s for s in FORMATS] == [".mp4", ".mov", ".mkv", ".webm", ".gif", "/"]
    assert output_format("A.MOV").format is FORMATS[".mov"]  # the extension's case does not matter
    folder = tmp_path / "frames"
    folder.mkdir()
    with pytest.raises(Exception, match="end it with / to write PNG frames"):
        output_format(folder)
    for fmt in FORMATS.values():
        codecs = [c for c in (fmt.video_codec, fmt.audio_codec) if c]
        assert all(c in av.codecs_available for c in codecs), fmt


@pytest.mark.parametrize("name", ["cut.mp4", "cut.webm", "cut.gif", "cut/"])
def test_a_render_that_fails_half_way_leaves_nothing(tmp_path, name):
    import numpy as np

    from imagetalk.media.video import write_video

    def frames():
        for i in range(10):
            if i == 6:
                raise KeyboardInterrupt  # Ctrl-C mid-render
            yield np.full((64, 64, 3), 20 * i, np.uint8)

    with pytest.raises(KeyboardInterrupt):
        write_video(tmp_path / name, frames(), 10, 25, np.zeros(8000, np.float32), 16000)
    assert _listing(tmp_path) == set()
