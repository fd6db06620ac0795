"""English words, acronyms, units and symbols inside Chinese text, through the real CLI."""

from __future__ import annotations

import json
import logging
import unicodedata

import pytest

from imagetalk.cli import main
from imagetalk.text import to_items
from imagetalk.text.english import loanwords, read_word
from imagetalk.types import Syllable


def pinyin_json(text, capsys):
    assert main(["pinyin", "--json", "--", text]) == 0  # "--": -5.5°C is no option
    return json.loads(capsys.readouterr().out)


def spoken(items):
    return [i["spoken"] for i in items if "spoken" in i]


def cited(items):
    return [i["pinyin"] for i in items if "pinyin" in i]


def texts(items):
    return [i["text"] for i in items if "pinyin" in i]


def covered(text, items):
    """Every letter and Han character of ``text`` is in the syllables' texts, in order."""
    keep = "".join(c for c in text if unicodedata.category(c)[0] in "LN" or c in "-'")
    joined = "".join(texts(items))
    letters = [c for c in keep if c.isascii() and c.isalpha() or "\u4e00" <= c <= "\u9fff"]
    pos = 0
    for c in letters:
        pos = joined.find(c, pos)
        assert pos >= 0, (c, joined)
        pos += 1


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("我用iPhone拍照", ["wo3", "yong4", "ai4", "feng1", "pai1", "zhao4"]),
        ("Hello大家好", ["ha1", "luo1", "da4", "jia1", "hao3"]),
        ("開Zoom會議", ["kai1", "zu1", "mu5", "hui4", "yi4"]),
        ("Hello 你好 OK，我用iPhone 15 Pro。",
         ["ha1", "luo1", "ni3", "hao3", "ou1", "kai1", "wo3", "yong4", "ai4", "feng1", "shi2", "wu3", "pu3", "rou2"]),
    ],
)  # fmt: skip
def test_issue_sentences(text, expected, capsys):
    items = pinyin_json(text, capsys)
    assert cited(items) == expected
    covered(text, items)


def test_word_texts_join_to_the_word(capsys):
    items = pinyin_json("我用iPhone拍照", capsys)
    english = [i for i in items if i["word"] == "iPhone"]
    assert [i["text"] for i in english] == ["iPhone", ""]  # the word on its first syllable
    assert [(i["initial"], i["final"], i["zhuyin"]) for i in english] == [("", "ai", "ㄞˋ"), ("f", "eng", "ㄈㄥ")]
    assert "".join(texts(items)) == "我用iPhone拍照"


def test_sandhi_and_display_still_work(capsys):
    items = pinyin_json("Hello 你好", capsys)
    assert spoken(items) == ["ha1", "luo1", "ni2", "hao3"]
    assert main(["pinyin", "我用iPhone拍照"]) == 0
    assert capsys.readouterr().out.startswith("我用iPhone拍照 | ㄨㄛˇ ㄩㄥˋ ㄞˋ ㄈㄥ")


@pytest.mark.parametrize(
    ("text", "expected_texts", "expected"),
    [
        ("A4", ["A", "四"], ["ei1", "si4"]),
        ("3D", ["三", "D"], ["san1", "di4"]),
        ("4K", ["四", "K"], ["si4", "kai4"]),
        ("5G", ["五", "G"], ["wu3", "ji4"]),
        ("MP3", ["M", "", "P", "三"], ["ai2", "mu5", "pi4", "san1"]),
        ("COVID-19", ["COVID", "", "", "十", "九"], ["kou1", "wei2", "de2", "shi2", "jiu3"]),
        ("A380", ["A", "三", "八", "零"], ["ei1", "san1", "ba1", "ling2"]),  # model numbers: digit by digit
        ("256GB", ["兩", "百", "五", "十", "六", "G", "B"], ["liang3", "bai3", "wu3", "shi2", "liu4", "ji4", "bi4"]),
        ("USB", ["U", "S", "", "B"], ["you1", "ai2", "si5", "bi4"]),
    ],
)  # fmt: skip
def test_letters_and_digits(text, expected_texts, expected, capsys):
    items = pinyin_json(text, capsys)
    assert texts(items) == expected_texts
    assert cited(items) == expected


@pytest.mark.parametrize(
    ("word", "expected"),
    [
        ("iPhones", ["ai4", "feng1", "si5"]),  # plural of a listed word
        ("Apps", ["ai4", "pu3"]),  # listed as it is
        ("YouTubeLive", ["you2", "tu3", "bo2", "lai4", "fu5"]),  # camelCase against the table
        ("WI-FI", ["wai1", "fa1"]),  # case-insensitive, hyphen kept
        ("LINE", ["lai4"]),
        ("IT", ["ai4", "ti4"]),  # short capitals are acronyms unless listed in capitals
    ],
)
def test_word_rules(word, expected):
    pieces, spelled = read_word(word)
    assert [r for _, _, rs in pieces for r in rs] == expected and not spelled
    assert pieces[0][0] == 0 and pieces[-1][1] == len(word)
    assert all(a[1] == b[0] for a, b in zip(pieces, pieces[1:], strict=False))


def test_unknown_word_is_spelled_with_a_warning(capsys, caplog):
    with caplog.at_level(logging.WARNING):
        items = pinyin_json("我說xyzzy", capsys)
    assert texts(items) == ["我", "說", "x", "", "", "y", "z", "z", "y"]
    assert cited(items)[2:] == ["ai2", "ke4", "si5", "wai1", "zei4", "zei4", "wai1"]
    assert "spelled 'xyzzy' letter by letter" in caplog.text


def test_nothing_vanishes(capsys):
    text = "Hello 你好 OK，我用iPhone 15 Pro。開Zoom會議，傳email給Boss，用Wi-Fi上YouTube。"
    items = pinyin_json(text, capsys)
    covered(text, items)
    assert "".join(texts(items)) == "Hello你好OK我用iPhone十五Pro開Zoom會議傳email給Boss用Wi-Fi上YouTube"


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("-5.5°C", "攝氏零下五點五度"), ("-5.5℃", "攝氏零下五點五度"), ("30°C", "攝氏三十度"),
        ("20~25°C", "攝氏二十到二十五度"), ("100°F", "華氏一百度"), ("-5度", "零下五度"), ("90°", "九十度"),
        ("3~5公里", "三到五公里"), ("3～5公里", "三到五公里"), ("3-5個", "三到五個"), ("2~3個", "兩到三個"),
        ("3~5km", "三到五公里"), ("10km", "十公里"), ("2kg", "兩公斤"), ("170cm", "一百七十公分"),
        ("5mm", "五公釐"), ("100m", "一百公尺"), ("500g", "五百公克"), ("350ml", "三百五十毫升"),
        ("60km/h", "六十公里每小時"), ("50%", "百分之五十"), ("５０％", "百分之五十"), ("5‰", "千分之五"),
        ("3×4", "三乘四"), ("8÷2", "八除以二"), ("1+1=2", "一加一等於二"), ("１＋１＝２", "一加一等於二"),
        ("5-3=2", "五減三等於二"), ("NT$100", "新台幣一百元"), ("US$5", "五美元"), ("¥30", "三十元"),
        ("€20", "二十歐元"), ("$5", "五美元"), ("2026-12-17", "二零二六年十二月十七日"),
    ],
)  # fmt: skip
def test_units_and_symbols(text, expected, capsys):
    assert "".join(texts(pinyin_json(text, capsys))) == expected


def test_full_width_letters_shown_as_typed(capsys):
    items = pinyin_json("ＯＫ用ｉＰｈｏｎｅ", capsys)
    assert texts(items)[:1] == ["ＯＫ"] and "ｉＰｈｏｎｅ" in texts(items)
    assert cited(items) == ["ou1", "kai1", "yong4", "ai4", "feng1"]


def test_table_is_valid_and_large():
    table = loanwords()  # raises on a bad row or a syllable that is not Mandarin
    assert len(table) >= 300
    for word in ("iPhone", "Hello", "OK", "Zoom", "Google", "Facebook", "YouTube", "LINE", "Wi-Fi", "email",
                 "App", "Pro", "Max", "Mini", "Plus", "Air", "Pad", "Mac", "Windows", "bye", "sorry", "party",
                 "Yes", "No", "Hi"):  # fmt: skip
        assert read_word(word)[1] is False and len(read_word(word)[0]) == 1, word


def test_say_speaks_the_english_words(tmp_path, astronaut_png, capsys):
    import av

    def seconds(text):
        out = tmp_path / f"{len(text)}.mp4"
        code = main(["say", str(astronaut_png), text, "--voice", "espeak", "--size", "128", "-o", str(out),
                     "--quiet"])  # fmt: skip
        assert code == 0, capsys.readouterr().err
        with av.open(str(out)) as container:
            samples = sum(frame.samples for frame in container.decode(audio=0))
            return samples / container.streams.audio[0].sample_rate

    without = seconds("我用拍照")
    with_words = seconds("我用iPhone拍照OK")
    n_extra = sum(isinstance(i, Syllable) for i in to_items("iPhoneOK"))
    assert n_extra == 4
    assert with_words > without + 0.1 * n_extra, (without, with_words)


def test_every_reading_can_be_voiced():
    """Every syllable of the table is one the neural voice and the syllable pool can say."""
    from imagetalk.speech.pinyin import baker_phones, toned_syllables

    pool = set(toned_syllables())
    for word, readings in loanwords().items():
        for reading in readings:
            assert baker_phones(reading) and reading in pool, (word, reading)


def test_long_latin_runs_are_quick():
    import time

    start = time.perf_counter()
    assert len(read_word("ab" * 2000)[0]) == 4000 and len(read_word("Ab" * 2000)[0]) == 4000
    assert time.perf_counter() - start < 2.0


def test_a_text_starting_with_a_minus_and_a_digit_is_text_not_an_option(capsys):
    from imagetalk.cli import main

    assert main(["pinyin", "-5.5°C 很冷", "--json"]) == 0
    spoken = [item["spoken"] for item in json.loads(capsys.readouterr().out) if "spoken" in item]
    assert spoken[:4] == ["she4", "shi4", "ling2", "xia4"] and spoken[-2:] == ["hen2", "leng3"]
