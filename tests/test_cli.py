"""The command line: outputs, JSON keys, and one-line errors with exit codes and no leftovers."""

from __future__ import annotations

import json
import subprocess
import sys

import cv2
import numpy as np
import pytest

from imagetalk.cli import main


def run(argv, capsys):
    code = main(argv)
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def test_help_teaches(capsys):
    with pytest.raises(SystemExit) as stop:
        main(["say", "--help"])
    assert stop.value.code == 0
    out = capsys.readouterr().out
    for word in ("--mask", "--timeline", "--fps", "--size", "--seed", "--text-file", "examples:"):
        assert word in out


def test_pinyin_json_items(capsys):
    code, out, _ = run(["pinyin", "你好，世界。", "--json"], capsys)
    assert code == 0
    items = json.loads(out)
    assert items[0] == {**items[0], "text": "你", "pinyin": "ni3", "initial": "n", "final": "i", "zhuyin": "ㄋㄧˇ"}
    assert set(items[0]) >= {"text", "pinyin", "spoken", "initial", "final", "zhuyin"}
    assert items[2] == {"pause": items[2]["pause"], "text": "，"} and items[2]["pause"] > 0
    assert [i["text"] for i in items if "pinyin" in i] == ["你", "好", "世", "界"]


def test_pinyin_reads_big5_file(tmp_path, capsys):
    path = tmp_path / "big5.txt"
    path.write_bytes("歡迎來到台灣".encode("cp950"))
    code, out, _ = run(["pinyin", "--text-file", str(path), "--json"], capsys)
    assert code == 0
    assert [i["pinyin"] for i in json.loads(out)] == ["huan1", "ying2", "lai2", "dao4", "tai2", "wan1"]


def test_fit_writes_mask_and_preview_and_say_uses_them(tmp_path, astronaut_png, capsys):
    mask, preview = tmp_path / "face.mask.json", tmp_path / "preview.png"
    code, _, err = run(["fit", str(astronaut_png), "-o", str(mask), "--preview", str(preview)], capsys)
    assert code == 0, err
    raw = json.loads(mask.read_text())
    assert raw["format"] == "imagetalk.fitted_mask" and len(raw["base"]) == 2 and len(raw["size"]) == 2
    picture = cv2.imread(str(preview))
    assert picture is not None and picture.shape[0] >= 512
    out = tmp_path / "with_mask.mp4"
    code, _, err = run(["say", str(astronaut_png), "你好", "--mask", str(mask), "-o", str(out), "--quiet"], capsys)
    assert code == 0, err
    assert out.stat().st_size > 1000


def test_box_fits_a_face_with_no_landmarks(tmp_path, capsys):
    blank = tmp_path / "oval.png"
    picture = np.full((300, 240, 3), 255, np.uint8)
    cv2.ellipse(picture, (120, 150), (80, 110), 0, 0, 360, (120, 160, 220), -1)
    cv2.imwrite(str(blank), picture)
    out = tmp_path / "boxed.mp4"
    code, _, err = run(["say", str(blank), "你好", "--box", "40,40,160,220", "-o", str(out), "--quiet"], capsys)
    assert code == 0, err
    assert out.exists()


def make_files(tmp_path):
    not_image = tmp_path / "notes.png"
    not_image.write_text("this is not a picture")
    empty = tmp_path / "empty.png"
    empty.write_bytes(b"")
    no_face = tmp_path / "wall.png"
    cv2.imwrite(str(no_face), np.full((200, 200, 3), 200, np.uint8))
    truncated = tmp_path / "cut.png"
    ok, data = cv2.imencode(".png", np.random.default_rng(0).integers(0, 255, (200, 200, 3), dtype=np.uint8))
    truncated.write_bytes(data.tobytes()[:500])
    broken_mask = tmp_path / "broken.mask.json"
    broken_mask.write_text("{oops")
    return {"not_image": not_image, "empty": empty, "no_face": no_face, "truncated": truncated,
            "broken_mask": broken_mask}


@pytest.mark.parametrize(("case", "code", "words"), [
    ("missing", 3, "does not exist"),
    ("not_image", 3, "not an image"),
    ("empty", 3, "empty"),
    ("truncated", 3, "not an image"),
    ("no_face", 4, "--box"),
    ("empty_text", 5, "empty"),
    ("punctuation_text", 5, "nothing speakable"),
    ("broken_mask", 6, "not valid JSON"),
    ("bad_fps", 2, "--fps"),
    ("missing_folder", 8, "does not exist"),
])
def test_bad_input_gives_one_line_and_leaves_no_file(tmp_path, astronaut_png, capsys, case, code, words):
    files = make_files(tmp_path)
    out = tmp_path / "out" / "video.mp4" if case == "missing_folder" else tmp_path / "video.mp4"
    image, text, extra = str(astronaut_png), "你好", []
    if case == "missing":
        image = str(tmp_path / "nobody.jpg")
    elif case in files and case != "broken_mask":
        image = str(files[case])
    elif case == "empty_text":
        text = "   "
    elif case == "punctuation_text":
        text = "。，！？"
    elif case == "broken_mask":
        extra = ["--mask", str(files["broken_mask"])]
    elif case == "bad_fps":
        extra = ["--fps", "0"]
    before = set(tmp_path.rglob("*"))
    got, _, err = run(["say", image, text, "-o", str(out), "--quiet", *extra], capsys)
    assert got == code, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("imagetalk: ") and words in lines[0], err
    assert set(tmp_path.rglob("*")) == before  # nothing written, not even a temporary file


def test_errors_have_no_traceback_in_a_real_process(tmp_path):
    result = subprocess.run([sys.executable, "-m", "imagetalk.cli", "say", str(tmp_path / "none.png"), "你好",
                             "-o", str(tmp_path / "x.mp4")], capture_output=True, text=True, timeout=120)
    assert result.returncode == 3
    assert result.stderr.count("\n") == 1 and "Traceback" not in result.stderr


def test_output_same_as_input_is_refused(tmp_path, astronaut_png, capsys):
    code, _, err = run(["fit", str(astronaut_png), "-o", str(astronaut_png)], capsys)
    assert code == 2 and "is the input" in err


def test_say_speaks_with_a_syllable_pool(tmp_path, astronaut_png, capsys):
    from imagetalk.speech import build_pool, get_voice

    pool = tmp_path / "pool"
    build_pool(pool, get_voice("espeak"), syllables=["ni3", "ni2", "hao3"])
    out, timeline = tmp_path / "pool.mp4", tmp_path / "pool.json"
    code, _, err = run(["say", str(astronaut_png), "你好", "--voice", f"pool:{pool}", "-o", str(out),
                        "--timeline", str(timeline), "--quiet"], capsys)
    assert code == 0, err
    syllables = json.loads(timeline.read_text())["syllables"]
    assert [s["text"] for s in syllables] == ["你", "好"]
    # The paper's pool speaks 3-4 syllables a second: each fits a 300-400 ms frame.
    for item in syllables:
        assert 0.25 <= item["end"] - item["start"] <= 0.45


def test_voices_lists_every_voice(capsys):
    code, out, _ = run(["voices"], capsys)
    assert code == 0
    lines = out.strip().splitlines()
    assert [line.split()[0] for line in lines][:4] == ["neural", "espeak", "pool:DIR", "zm_yunjian"]
    assert "not cleared for commercial use" in lines[0] and "commercial use ok" in lines[1]


def test_fit_by_points_then_say(tmp_path, astronaut_png, capsys):
    mask = tmp_path / "points.json"
    code, _, err = run(["fit", str(astronaut_png), "-o", str(mask), "--points", "205,125;250,128;213,175;247,177"],
                       capsys)
    assert code == 0, err
    assert json.loads(mask.read_text())["source"] == "points"
    code, _, err = run(["fit", str(astronaut_png), "-o", str(mask), "--points", "1,2;3"], capsys)
    assert code == 2 and "--points" in err


def test_say_uses_a_user_expression_pool(tmp_path, astronaut_png, capsys):
    from imagetalk.face.mask import load_talk_mask
    from imagetalk.pipeline import expression_pool

    vertices = len(load_talk_mask().vertices)
    pool = tmp_path / "mine.json"
    # A user who redrew "open" as barely moving the mouth.
    pool.write_text(json.dumps({"format": "imagetalk.expressions", "version": 1,
                                "expressions": {"open": [[0.0, 0.001]] * vertices}}))
    merged = expression_pool(pool)
    assert merged.offsets["open"].max() == 0.001 and "spread" in merged.offsets
    out = tmp_path / "mine.mp4"
    code, _, err = run(["say", str(astronaut_png), "八", "--pool", str(pool), "-o", str(out), "--quiet"], capsys)
    assert code == 0, err
    pool.write_text(json.dumps({"format": "imagetalk.expressions", "expressions": {"open": [[0, 0]]}}))
    code, _, err = run(["say", str(astronaut_png), "八", "--pool", str(pool), "-o", str(out), "--quiet"], capsys)
    assert code == 6 and "'open'" in err
