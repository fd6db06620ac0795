"""A catalogue of bad (and awkward) input, run through the real command line.

Every case checks: the documented exit code; one line ``imagetalk: ...`` on standard error naming the
problem (and, for errors, a fix); no traceback; and that the output folder holds exactly what it held before
(no partial video and no temporary ``.NAME.*.part.mp4``), or, for the cases that must work, one new playable
MP4. The pictures are made here from ``skimage.data.astronaut`` (no binary fixtures). Cases that show a bug
were marked ``xfail(strict=True)`` until fixed; docs/reliability.md lists them.

Heavier runs (Ctrl-C and kill mid-render, the progress bar on a terminal, a 10,000 px photo, 100,000
characters) are marked ``slow``.
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
import wave
from pathlib import Path

import cv2
import numpy as np
import pytest

from imagetalk.cli import main

PIL = pytest.importorskip("PIL.Image")
Image = PIL

FAST = ["--voice", "espeak", "--size", "64", "--fps", "10", "--quiet"]
BOX = ["--box", "150,90,200,260"]  # the astronaut's face, so text and setting cases skip face finding


# ---------------------------------------------------------------- building the bad inputs


def _save(folder: Path, name: str, pixels: np.ndarray, **options) -> Path:
    path = folder / name
    Image.fromarray(pixels).save(path, **options)
    return path


@pytest.fixture(scope="session")
def bad(tmp_path_factory, astronaut) -> dict[str, Path]:
    """Every awkward input file, keyed by case name."""
    folder = tmp_path_factory.mktemp("bad")
    a = astronaut
    files: dict[str, Path] = {}
    files["good"] = _save(folder, "astronaut.png", a)
    files["empty"] = folder / "empty.png"
    files["empty"].write_bytes(b"")
    png = (folder / "astronaut.png").read_bytes()
    files["truncated_png"] = folder / "cut.png"
    files["truncated_png"].write_bytes(png[: len(png) // 2])
    jpeg = _save(folder, "astronaut.jpg", a, quality=90).read_bytes()
    files["truncated_jpeg"] = folder / "cut.jpg"
    files["truncated_jpeg"].write_bytes(jpeg[: len(jpeg) // 2])
    files["text_as_png"] = folder / "notes.png"
    files["text_as_png"].write_text("this is a shopping list, not a picture\n")
    files["wav"] = folder / "sound.wav"
    with wave.open(str(files["wav"]), "wb") as sound:
        sound.setnchannels(1)
        sound.setsampwidth(2)
        sound.setframerate(8000)
        sound.writeframes(b"\0\0" * 800)
    files["wav_as_png"] = folder / "sound.png"
    files["wav_as_png"].write_bytes(files["wav"].read_bytes())
    files["one_pixel"] = _save(folder, "dot.png", np.full((1, 1, 3), 128, np.uint8))
    files["png16"] = folder / "deep.png"
    cv2.imwrite(str(files["png16"]), cv2.cvtColor(a, cv2.COLOR_RGB2BGR).astype(np.uint16) * 257)
    files["cmyk"] = folder / "cmyk.jpg"
    Image.fromarray(a).convert("CMYK").save(files["cmyk"])
    rgba = np.dstack([a, np.full(a.shape[:2], 255, np.uint8)])
    rgba[:80, :, 3] = 0  # a transparent band above the head
    files["rgba"] = _save(folder, "cutout.png", rgba)
    files["palette_gif"] = folder / "palette.gif"
    Image.fromarray(a).convert("P", palette=Image.Palette.ADAPTIVE).save(files["palette_gif"])
    # EXIF orientation 6 ("rotate 90 clockwise to view"): store the upright 400x512 picture turned
    # counter-clockwise, so only a reader that honours the tag sees an upright face of that size.
    upright = np.ascontiguousarray(a[:, 56:456])
    exif = Image.Exif()
    exif[0x0112] = 6
    files["exif"] = folder / "turned.jpg"
    Image.fromarray(np.ascontiguousarray(np.rot90(upright, 1))).save(files["exif"], exif=exif, quality=92)
    frames = [Image.fromarray(a), Image.fromarray(np.zeros_like(a))]
    files["animated_gif"] = folder / "anim.gif"
    frames[0].save(files["animated_gif"], save_all=True, append_images=frames[1:], duration=100, loop=0)
    files["animated_webp"] = folder / "anim.webp"
    frames[0].save(files["animated_webp"], save_all=True, append_images=frames[1:], duration=100, loop=0)
    files["blank"] = _save(folder, "wall.png", np.full((300, 300, 3), 200, np.uint8))
    # Not a real profile (none ships with scikit-image): the face squeezed to a quarter of its width,
    # which is what a face turned far away looks like to a frontal detector.
    files["profile"] = _save(folder, "side.png", cv2.resize(a, (128, 512), interpolation=cv2.INTER_AREA))
    # Two faces: the astronaut, and beside her a copy at 70 % (so the left one is the largest).
    small = cv2.resize(a, (358, 358), interpolation=cv2.INTER_AREA)
    right = np.full_like(a, 255)
    right[77:435, 77:435] = small
    files["two_faces"] = _save(folder, "two.png", np.concatenate([a, right], axis=1))
    files["directory"] = folder / "a_folder.png"
    files["directory"].mkdir()
    return files


def _good_mask(folder: Path) -> dict:
    from imagetalk.face.mask import fit_to_box, load_talk_mask, save_fitted_mask

    path = folder / "good.mask.json"
    save_fitted_mask(fit_to_box(load_talk_mask(), (150, 90, 200, 260), (512, 512)), path)
    return json.loads(path.read_text())


def _good_timeline() -> dict:
    from imagetalk.animate.export import timeline_to_json
    from imagetalk.pipeline import Settings, animate, speak

    return timeline_to_json(animate(speak("你好", "espeak"), Settings(voice="espeak")))


def _mutated(base: dict, change) -> dict:
    copy = json.loads(json.dumps(base))
    change(copy)
    return copy


def _swap(vertices: list, i: int, j: int) -> None:
    vertices[i], vertices[j] = vertices[j], vertices[i]


@pytest.fixture(scope="session")
def data_files(tmp_path_factory) -> dict[str, Path]:
    """Mask and timeline files, good and broken, plus text files."""
    folder = tmp_path_factory.mktemp("data")
    mask = _good_mask(folder)
    timeline = _good_timeline()
    files: dict[str, Path] = {}

    def write(name: str, content) -> None:
        path = folder / name
        if isinstance(content, bytes):
            path.write_bytes(content)
        elif isinstance(content, str):
            path.write_text(content, encoding="utf-8")
        else:  # json.dumps writes NaN and Infinity, as a hand-edited or foreign file might hold
            path.write_text(json.dumps(content), encoding="utf-8")
        files[name] = path

    write("mask_good.json", mask)
    write("mask_not_json.json", "{\"format\": \"imagetalk.fitted_mask\", ")
    write("mask_version.json", _mutated(mask, lambda m: m.__setitem__("version", 99)))
    write("mask_missing.json", _mutated(mask, lambda m: m.pop("vertices")))
    write("mask_nan.json", _mutated(mask, lambda m: m["vertices"][40].__setitem__(0, math.nan)))
    write("mask_inf.json", _mutated(mask, lambda m: m["base"].__setitem__(1, math.inf)))
    write("mask_count.json", _mutated(mask, lambda m: m["vertices"].pop()))
    write("mask_vertex_len.json", _mutated(mask, lambda m: m["vertices"][5].append(1.0)))
    write("mask_far.json", _mutated(mask, lambda m: m["vertices"][40].__setitem__(0, 1e308)))
    write("mask_folded.json", _mutated(mask, lambda m: (_swap(m["vertices"], 20, 100), _swap(m["vertices"], 60, 61))))
    write("mask_other_shape.json", _mutated(mask, lambda m: m.__setitem__("image_size", [10**300, 5])))
    write("mask_list.json", [1, 2, 3])
    write("tl_good.json", timeline)
    write("tl_not_json.json", "[[[")
    write("tl_version.json", _mutated(timeline, lambda t: t.__setitem__("version", 7)))
    write("tl_missing.json", _mutated(timeline, lambda t: t.pop("keys")))
    write("tl_nan.json", _mutated(timeline, lambda t: t.__setitem__("duration", math.nan)))
    write("tl_inf_key.json", _mutated(timeline, lambda t: t["keys"][1].__setitem__("time", math.inf)))
    write("tl_shape.json", _mutated(timeline, lambda t: t["keys"][1].__setitem__("shape", "beak")))
    write("tl_order.json", _mutated(timeline, lambda t: t["keys"].reverse()))
    write("tl_head_short.json", _mutated(timeline, lambda t: t.__setitem__("head", [[0.0, 0.1]])))
    write("tl_negative.json", _mutated(timeline, lambda t: t.__setitem__("duration", -5.0)))
    write("tl_endless.json", _mutated(timeline, lambda t: t.__setitem__("duration", 1e12)))
    write("tl_emotion.json", _mutated(timeline, lambda t: t.__setitem__(
        "emotions", [{"start": 0.0, "end": 1.0, "name": "smug", "strength": 1.0}])))
    write("tl_head_far.json", _mutated(timeline, lambda t: t.__setitem__("head", [[0.0, 1e300, 1e300, 1e300]])))
    write("text_utf8_bad.txt", "你好".encode() + b"\x80\xff\xfe\x80")
    write("text_big5_bad.txt", b"\xa7\x41\x81\x30\xff\xff")
    write("text_nul.txt", "你\x00好\x00".encode())
    write("text_big5_good.txt", "你好".encode("cp950"))
    write("text_latin1.txt", "café".encode("latin-1"))
    return files


# ---------------------------------------------------------------- the catalogue
#
# Each case: (id, argv-builder, expected exit code, words the one-line message must contain).
# argv-builders take (bad, data_files, out_path) and return the arguments after "imagetalk".


def _say(image_key, text="你好", extra=()):
    def build(bad, data, out):
        return ["say", str(bad[image_key]), *([text] if text is not None else []), "-o", str(out), *FAST,
                *extra]
    return build


def _say_box(text="你好", extra=()):
    def build(bad, data, out):
        return ["say", str(bad["good"]), *([text] if text is not None else []), "-o", str(out), *FAST, *BOX,
                *extra]
    return build


def _say_file(key, extra=()):
    def build(bad, data, out):
        return ["say", str(bad["good"]), "--text-file", str(data[key]), "-o", str(out), *FAST, *BOX, *extra]
    return build


def _say_mask(key):
    def build(bad, data, out):
        return ["say", str(bad["good"]), "你好", "--mask", str(data[key]), "-o", str(out), *FAST]
    return build


def _replay(key):
    def build(bad, data, out):
        return ["say", str(bad["good"]), "--from-timeline", str(data[key]), "-o", str(out), *FAST, *BOX]
    return build


CASES = [
    # ---- images
    ("missing_image", lambda b, d, o: ["say", str(b["good"].parent / "nobody.png"), "你好", "-o", str(o), *FAST],
     3, "does not exist"),
    ("image_is_folder", _say("directory"), 3, "folder"),
    ("empty_image", _say("empty"), 3, "empty"),
    ("truncated_png", _say("truncated_png"), 3, "truncated"),
    pytest.param("truncated_jpeg", _say("truncated_jpeg"), 3, "truncated"),
    ("text_renamed_png", _say("text_as_png"), 3, "not an image"),
    ("wav_file", _say("wav"), 3, "give a PNG or JPEG"),
    ("wav_renamed_png", _say("wav_as_png"), 3, "not an image"),
    ("one_pixel", _say("one_pixel"), 3, "1x1"),
    ("png_16_bit", _say("png16"), 0, "wrote"),
    ("cmyk_jpeg", _say("cmyk"), 0, "wrote"),
    ("rgba_transparent", _say("rgba"), 0, "wrote"),
    ("palette_gif", _say("palette_gif"), 0, "wrote"),
    ("animated_gif_first_frame", _say("animated_gif"), 0, "wrote"),
    ("animated_webp_first_frame", _say("animated_webp"), 0, "wrote"),
    ("no_face", _say("blank"), 4, "--box"),
    ("face_index_too_big", _say("two_faces", extra=["--face", "9"]), 2, "only 2 face"),
    ("face_index_negative", _say("good", extra=["--face", "-1"]), 2, "--face"),
    # ---- text
    ("text_missing", _say_box(text=None), 5, "no text given"),
    ("text_empty", _say_box(""), 5, "empty"),
    ("text_whitespace", _say_box(" \t\n\u3000 "), 5, "empty"),
    ("text_punctuation", _say_box("。，！？……"), 5, "nothing speakable"),
    ("text_emoji", _say_box("😀🎉👍"), 5, "nothing speakable"),
    ("text_symbols_only", _say_box("★☺♪"), 5, "nothing speakable"),
    ("text_latin_lower", _say_box("hello world"), 0, "wrote"),
    ("text_mixed", _say_box("ABC 你好 abc 123，OK！"), 0, "wrote"),
    ("text_control_chars", _say_box("你\x01好\x07\x1b[31m"), 0, "wrote"),
    ("text_rtl_marks", _say_box("\u200f你好\u200e\u202e世界\u202c"), 0, "wrote"),
    ("text_nul_bytes_file", _say_file("text_nul.txt"), 0, "wrote"),
    ("text_big5_file", _say_file("text_big5_good.txt"), 0, "wrote"),
    ("text_invalid_utf8", _say_file("text_utf8_bad.txt"), 5, "not valid UTF-8"),
    ("text_invalid_big5", _say_file("text_big5_bad.txt", extra=["--encoding", "cp950"]), 5, "not valid cp950"),
    ("text_latin1_forced_utf8", _say_file("text_latin1.txt", extra=["--encoding", "utf-8"]), 5, "--encoding"),
    ("text_unknown_encoding", _say_file("text_big5_good.txt", extra=["--encoding", "klingon"]), 2,
     "unknown text encoding"),
    ("text_file_missing", lambda b, d, o: ["say", str(b["good"]), "--text-file", str(o.parent / "none.txt"),
                                           "-o", str(o), *FAST], 5, "cannot read text file"),
    ("text_and_file", lambda b, d, o: ["say", str(b["good"]), "你好", "--text-file", str(d["text_nul.txt"]),
                                       "-o", str(o), *FAST], 2, "not both"),
    # ---- masks
    ("mask_missing_file", lambda b, d, o: ["say", str(b["good"]), "你好", "--mask", str(o.parent / "no.json"),
                                           "-o", str(o), *FAST], 6, "does not exist"),
    ("mask_not_json", _say_mask("mask_not_json.json"), 6, "not valid JSON"),
    ("mask_not_object", _say_mask("mask_list.json"), 6, "not an Image Talk mask"),
    ("mask_wrong_version", _say_mask("mask_version.json"), 6, "version 99"),
    ("mask_missing_field", _say_mask("mask_missing.json"), 6, "'vertices'"),
    ("mask_nan", _say_mask("mask_nan.json"), 6, "not finite"),
    ("mask_inf", _say_mask("mask_inf.json"), 6, "not finite"),
    ("mask_vertex_count", _say_mask("mask_count.json"), 6, "173 vertices"),
    ("mask_vertex_length", _say_mask("mask_vertex_len.json"), 6, "vertices[5]"),
    ("mask_folded", _say_mask("mask_folded.json"), 6, "folds triangles"),
    pytest.param("mask_other_shape", _say_mask("mask_other_shape.json"), 6, "image_size"),
    # ---- timelines
    ("timeline_missing_file", lambda b, d, o: ["say", str(b["good"]), "--from-timeline", str(o.parent / "n.json"),
                                               "-o", str(o), *FAST, *BOX], 9, "does not exist"),
    ("timeline_not_json", _replay("tl_not_json.json"), 9, "not valid JSON"),
    ("timeline_wrong_version", _replay("tl_version.json"), 9, "version 7"),
    ("timeline_missing_keys", _replay("tl_missing.json"), 9, "'keys'"),
    ("timeline_nan", _replay("tl_nan.json"), 9, "not a finite"),
    ("timeline_inf_time", _replay("tl_inf_key.json"), 9, "not a finite"),
    ("timeline_unknown_shape", _replay("tl_shape.json"), 9, "beak"),
    ("timeline_out_of_order", _replay("tl_order.json"), 9, "time order"),
    ("timeline_short_head_key", _replay("tl_head_short.json"), 9, "'head'"),
    pytest.param("timeline_negative_duration", _replay("tl_negative.json"), 9, "duration"),
    pytest.param("timeline_endless", _replay("tl_endless.json"), 9, "duration"),
    pytest.param("timeline_unknown_emotion", _replay("tl_emotion.json"), 9, "smug"),
    pytest.param("timeline_head_out_of_range", _replay("tl_head_far.json"), 9, "'head'"),
    # ---- settings
    ("fps_zero", _say_box(extra=["--fps", "0"]), 2, "--fps 0"),
    ("fps_huge", _say_box(extra=["--fps", "1000"]), 2, "--fps 1000"),
    ("size_zero", _say_box(extra=["--size", "0"]), 2, "--size 0"),
    ("size_huge", _say_box(extra=["--size", "100000"]), 2, "--size 100000"),
    ("rate_out_of_range", _say_box(extra=["--rate", "9"]), 2, "--rate"),
    ("voice_unknown", _say_box(extra=["--voice", "robot"]), 2, "unknown voice"),
    ("voice_pool_missing", _say_box(extra=["--voice", "pool:/nonexistent/pool"]), 7, "pool"),
    ("emotion_unknown", _say_box(extra=["--emotion", "smug"]), 2, "unknown emotion"),
    pytest.param("box_malformed", _say_box(extra=["--box", "1,2,3"]), 2, "--box"),
    pytest.param("fps_not_a_number", _say_box(extra=["--fps", "fast"]), 2, "--fps"),
    ("output_missing_folder", lambda b, d, o: ["say", str(b["good"]), "你好", "-o", str(o.parent / "no" / "x.mp4"),
                                               *FAST, *BOX], 8, "does not exist"),
    ("output_under_proc", lambda b, d, o: ["say", str(b["good"]), "你好", "-o", "/proc/imagetalk_test.mp4",
                                           *FAST, *BOX], 8, "cannot write"),
    ("output_file_as_folder", lambda b, d, o: ["say", str(b["good"]), "你好", "-o", str(b["good"]) + "/x.mp4",
                                               *FAST, *BOX], 8, "is a file, not a folder"),
    ("output_is_folder", lambda b, d, o: ["say", str(b["good"]), "你好", "-o", str(o.parent), *FAST, *BOX], 8,
     "is a folder"),
    ("output_is_input", lambda b, d, o: ["say", str(b["good"]), "你好", "-o", str(b["good"]), *FAST, *BOX], 2,
     "is the input"),
    ("timeline_export_is_input", lambda b, d, o: ["say", str(b["good"]), "你好", "-o", str(o), "--timeline",
                                                  str(b["good"]), *FAST, *BOX], 2, "is the input"),
]


def _listing(*folders: Path) -> set[tuple[str, int]]:
    return {(str(p), p.stat().st_size) for folder in folders for p in folder.rglob("*") if p.is_file()}


def _assert_playable(path: Path) -> None:
    import av

    with av.open(str(path)) as container:
        assert container.streams.video and container.streams.audio
        frame = next(container.decode(video=0))
        assert frame.width > 0


@pytest.mark.parametrize(("case", "build", "code", "words"), CASES, ids=[
    c.values[0] if hasattr(c, "values") else c[0] for c in CASES])
def test_catalogue(tmp_path, bad, data_files, capsys, case, build, code, words):
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    out = out_dir / "video.mp4"
    argv = build(bad, data_files, out)
    watched = (out_dir, bad["good"].parent, data_files["mask_good.json"].parent)
    before = _listing(*watched)
    try:
        got = main(argv)
    except SystemExit as stop:  # argparse's own errors
        got = stop.code
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert got == code, err
    assert "Traceback" not in err
    after = _listing(*watched)
    if code == 0:
        assert lines[-1].startswith("wrote ") and words in lines[-1], err
        assert all(line.startswith("imagetalk: warning: ") for line in lines[:-1]), err
        assert after - before == {(str(out), out.stat().st_size)}, after - before
        _assert_playable(out)
    else:
        assert len(lines) == 1 and lines[0].startswith("imagetalk: ") and words in lines[0], err
        assert after == before, after ^ before  # nothing written, not even a temporary file


# ---------------------------------------------------------------- cases that need a look at the result


def _fit(argv, capsys) -> tuple[int, str]:
    code = main(argv)
    return code, capsys.readouterr().err


def test_exif_orientation_is_honoured(tmp_path, bad, capsys):
    out = tmp_path / "m.json"
    code, err = _fit(["fit", str(bad["exif"]), "-o", str(out)], capsys)
    assert code == 0, err
    mask = json.loads(out.read_text())
    assert mask["image_size"] == [400, 512]  # the upright size, not the stored 512x400
    assert abs(mask["angle"]) < 0.3  # an upright face, not one lying on its side


def test_several_faces_largest_first_and_face_picks_another(tmp_path, bad, capsys):
    centres = []
    for index in (0, 1):
        out = tmp_path / f"face{index}.json"
        code, err = _fit(["fit", str(bad["two_faces"]), "-o", str(out), "--face", str(index)], capsys)
        assert code == 0, err
        centres.append(np.mean(json.loads(out.read_text())["vertices"], axis=0)[0])
    assert centres[0] < 512 < centres[1]  # the full-size astronaut is on the left


def test_profile_face_is_fitted_or_refused_clearly(tmp_path, bad, capsys):
    code, err = _fit(["fit", str(bad["profile"]), "-o", str(tmp_path / "p.json")], capsys)
    assert code in (0, 4), err
    if code == 4:
        assert err.count("\n") == 1 and "--box" in err


def test_rgba_is_composited_on_white():
    from imagetalk.media.image import load_image

    folder = Path(os.environ.get("TMPDIR", "/tmp"))
    path = folder / f"rgba_{os.getpid()}.png"
    pixels = np.zeros((64, 64, 4), np.uint8)
    pixels[..., 0] = 255  # red, fully transparent in the top half
    pixels[32:, :, 3] = 255
    Image.fromarray(pixels, "RGBA").save(path)
    try:
        image = load_image(path)
    finally:
        path.unlink()
    assert (image[:32] == 255).all()  # white where transparent
    assert (image[40, 10] == [255, 0, 0]).all()


# ---------------------------------------------------------------- a real process: no traceback, ever

SUBPROCESS_CASES = [
    ("not_an_image", lambda b, d, o: ["say", str(b["text_as_png"]), "你好", "-o", str(o), *FAST], 3),
    ("bad_utf8", lambda b, d, o: ["say", str(b["good"]), "--text-file", str(d["text_utf8_bad.txt"]), "-o", str(o),
                                  *FAST], 5),
    ("mask_nan", _say_mask("mask_nan.json"), 6),
    ("output_under_proc", lambda b, d, o: ["say", str(b["good"]), "你好", "-o", "/proc/x.mp4", *FAST, *BOX], 8),
    ("timeline_order", _replay("tl_order.json"), 9),
    pytest.param("mask_far_vertex", _say_mask("mask_far.json"), 6),
    pytest.param("timeline_negative_duration", _replay("tl_negative.json"), 9),
]


@pytest.mark.parametrize(("case", "build", "code"), SUBPROCESS_CASES,
                         ids=[c.values[0] if hasattr(c, "values") else c[0] for c in SUBPROCESS_CASES])
def test_real_process_prints_one_line(tmp_path, bad, data_files, case, build, code):
    out = tmp_path / "video.mp4"
    result = subprocess.run([sys.executable, "-m", "imagetalk.cli", *build(bad, data_files, out)],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == code, result.stderr
    assert "Traceback" not in result.stderr
    assert result.stderr.count("\n") == 1 and result.stderr.startswith("imagetalk: "), result.stderr
    assert list(tmp_path.iterdir()) == []


# ---------------------------------------------------------------- slow: big inputs, signals, the progress bar


def _peak_rss_mb(command: list[str], timeout: float) -> tuple[subprocess.CompletedProcess, float, float]:
    started = time.perf_counter()
    result = subprocess.run(["/usr/bin/time", "-f", "PEAK_KB=%M", *command], capture_output=True, text=True,
                            timeout=timeout)
    elapsed = time.perf_counter() - started
    peak = [line for line in result.stderr.splitlines() if line.startswith("PEAK_KB=")]
    return result, int(peak[-1].split("=")[1]) / 1024, elapsed


needs_time = pytest.mark.skipif(not Path("/usr/bin/time").exists(), reason="GNU time is not installed")


@pytest.fixture(scope="session")
def huge_photo(tmp_path_factory, astronaut) -> Path:
    path = tmp_path_factory.mktemp("huge") / "huge.jpg"
    Image.fromarray(cv2.resize(astronaut, (10000, 10000), interpolation=cv2.INTER_LINEAR)).save(path, quality=80)
    return path


@pytest.mark.slow
@needs_time
def test_huge_image_fits_without_memory_blow_up(tmp_path, huge_photo):
    result, peak_mb, _ = _peak_rss_mb(["imagetalk", "fit", str(huge_photo), "-o", str(tmp_path / "m.json")], 300)
    assert result.returncode == 0, result.stderr
    print(f"fit on 10000x10000: peak {peak_mb:.0f} MB")
    assert peak_mb < 1500


@pytest.mark.slow
@needs_time
def test_huge_image_says_on_a_downscaled_copy(tmp_path, huge_photo):
    out = tmp_path / "h.mp4"
    result, peak_mb, elapsed = _peak_rss_mb(["imagetalk", "say", str(huge_photo), "你好", "-o", str(out),
                                             "--voice", "espeak", "--quiet"], 300)
    assert result.returncode == 0, result.stderr
    print(f"say on 10000x10000: peak {peak_mb:.0f} MB in {elapsed:.0f} s")
    # The photo is decoded at half size and animated at 4096 px; the video comes out at 1920 px, where the
    # H.264 encoder alone holds about 350 MB. Full size would be about 2.1 GB and a minute.
    assert peak_mb < 1000 and elapsed < 20


@pytest.mark.slow
@needs_time
def test_100k_characters_are_read_in_bounded_time_and_memory(tmp_path):
    sentence = "今天天氣很好，我們一起去公園散步。"
    text = tmp_path / "long.txt"
    text.write_text((sentence * (100_000 // len(sentence) + 1))[:100_000], encoding="utf-8")
    result, peak_mb, elapsed = _peak_rss_mb(["imagetalk", "pinyin", "--text-file", str(text), "--json"], 300)
    assert result.returncode == 0, result.stderr
    assert len(json.loads(result.stdout)) > 80_000
    print(f"pinyin of 100,000 characters: {elapsed:.1f} s, peak {peak_mb:.0f} MB")
    assert elapsed < 60 and peak_mb < 1000


def _long_say(tmp_path: Path, astronaut_png: Path) -> tuple[list[str], Path]:
    text = tmp_path / "long.txt"
    text.write_text("今天天氣很好，我們一起去公園散步。" * 60, encoding="utf-8")
    out = tmp_path / "long.mp4"
    return ([sys.executable, "-m", "imagetalk.cli", "say", str(astronaut_png), "--text-file", str(text), "-o",
             str(out), "--voice", "espeak", "--size", "256", "--quiet"], out)


def _wait_for_temp(folder: Path, process: subprocess.Popen, timeout: float = 60.0) -> list[Path]:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and process.poll() is None:
        temps = list(folder.glob(".long.*.part.mp4"))
        if temps and temps[0].stat().st_size > 0:
            return temps
        time.sleep(0.05)
    raise AssertionError("rendering never started")


@pytest.mark.slow
def test_ctrl_c_mid_render_leaves_nothing(tmp_path, astronaut_png):
    command, out = _long_say(tmp_path, astronaut_png)
    process = subprocess.Popen(command, stderr=subprocess.PIPE, text=True)
    _wait_for_temp(tmp_path, process)
    time.sleep(1.5)
    process.send_signal(signal.SIGINT)
    _, err = process.communicate(timeout=60)
    assert process.returncode == 130, err
    assert err.strip().splitlines() == ["imagetalk: interrupted; no output was written"], err
    assert not out.exists()
    assert list(tmp_path.glob(".long.*")) == []


@pytest.mark.slow
def test_kill_mid_render_never_leaves_a_file_under_the_output_name(tmp_path, astronaut_png):
    command, out = _long_say(tmp_path, astronaut_png)
    process = subprocess.Popen(command, stderr=subprocess.DEVNULL)
    _wait_for_temp(tmp_path, process)
    time.sleep(1.5)
    process.kill()
    process.wait(timeout=30)
    assert not out.exists()
    leftovers = sorted(p.name for p in tmp_path.glob(".long.*"))
    print(f"after SIGKILL, left behind: {leftovers}")  # expected: one .long.XXXX.part.mp4 (see reliability.md)
    assert all(name.endswith(".part.mp4") for name in leftovers)


@pytest.mark.slow
@pytest.mark.skipif(not Path("/usr/bin/script").exists(), reason="script(1) is not installed")
def test_progress_bar_with_eta_on_a_terminal(tmp_path, astronaut_png):
    out = tmp_path / "p.mp4"
    # A pty from script(1) has 0 columns unless told, and tqdm then draws nothing.
    inner = (f"stty cols 100 rows 30; {sys.executable} -m imagetalk.cli say {astronaut_png} "
             f"今天天氣很好，我們一起去公園散步。 -o {out} --voice espeak --size 128")
    result = subprocess.run(["/usr/bin/script", "-qec", inner, "/dev/null"], capture_output=True, text=True,
                            timeout=300, stdin=subprocess.DEVNULL)
    assert result.returncode == 0, result.stdout
    screen = result.stdout
    assert "rendering" in screen and ("frame/s" in screen or "s/frame" in screen), screen[-500:]
    assert "<" in screen  # tqdm's "elapsed<remaining" ETA
    assert out.exists()
