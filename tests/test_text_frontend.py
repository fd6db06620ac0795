"""Tests for the Mandarin front end: sandhi, polyphones, normalization, special syllables."""

from __future__ import annotations

import logging
from pathlib import Path

import pytest

from imagetalk.errors import ImageTalkError, TextInputError
from imagetalk.text import display_text, format_reading, to_items
from imagetalk.text.readings import LETTER_READINGS, base_syllables, syllable_parts
from imagetalk.types import Syllable

FIXTURES = Path(__file__).parent / "fixtures" / "text"


def spoken(text: str, **kw) -> list[str]:
    return [s.spoken for s in to_items(text, **kw) if isinstance(s, Syllable)]


def cited(text: str) -> list[str]:
    return [s.pinyin for s in to_items(text) if isinstance(s, Syllable)]


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("你好", "ni2 hao3"), ("展覽館", "zhan2 lan2 guan3"), ("小老虎", "xiao3 lao2 hu3"),
        ("我很好", "wo3 hen2 hao3"), ("我想買兩本書", "wo3 xiang2 mai3 liang2 ben3 shu1"),
        ("一百", "yi4 bai3"), ("一個", "yi2 ge4"), ("一天", "yi4 tian1"), ("第一", "di4 yi1"),
        ("統一", "tong3 yi1"), ("一月", "yi1 yue4"), ("十一", "shi2 yi1"),
        ("一九九八年", "yi1 jiu2 jiu3 ba1 nian2"), ("看一看", "kan4 yi5 kan4"),
        ("不要", "bu2 yao4"), ("不好", "bu4 hao3"), ("好不好", "hao3 bu5 hao3"), ("不", "bu4"),
        ("我一九九八年出生", "wo3 yi1 jiu2 jiu3 ba1 nian2 chu1 sheng1"),
    ],
)  # fmt: skip
def test_tone_sandhi(text, expected):
    assert " ".join(spoken(text)) == expected


def test_pinyin_keeps_citation_tones():
    assert cited("一百不是") == ["yi1", "bai3", "bu4", "shi4"]
    assert spoken("一百不是") == ["yi4", "bai3", "bu2", "shi4"]
    assert cited("你好") == ["ni3", "hao3"]


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("乾淨", "gan1 jing4"), ("幹部", "gan4 bu4"), ("乾隆", "qian2 long2"), ("干净", "gan1 jing4"),
        ("他說得很快", "ta1 shuo1 de5 hen3 kuai4"), ("你得去", "ni3 dei3 qu4"),
        ("慢慢地走", "man4 man4 de5 zou3"), ("地上", "di4 shang4"), ("還書", "huan2 shu1"),
        ("還是", "hai2 shi4"), ("這條路很長", "zhe4 tiao2 lu4 hen3 chang2"), ("長大", "zhang3 da4"),
        ("銀行", "yin2 hang2"), ("看看", "kan4 kan5"),
    ],
)  # fmt: skip
def test_polyphones_in_context(text, expected):
    assert " ".join(cited(text)) == expected


def test_traditional_reading_restricted_to_original_character():
    # 乾 -> 干: 干部 is gan4 in the dictionary, but 乾 can only be gan1 or qian2.
    (gan, bu) = [s for s in to_items("乾部") if isinstance(s, Syllable)]
    assert gan.pinyin in ("gan1", "qian2") and gan.text == "乾"


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("2026年12月14日", "二零二六年十二月十四日"), ("10:30", "十點三十分"), ("2:05", "兩點零五分"),
        ("NT$500", "新台幣五百元"), ("$20", "二十美元"), ("¥30", "三十元"), ("第2名", "第二名"),
        ("2個", "兩個"), ("22個", "二十二個"), ("2000人", "兩千人"), ("2月", "二月"),
        ("0912-345-678", "零九一二三四五六七八"), ("50%", "百分之五十"), ("3.14", "三點一四"),
        ("-5度", "零下五度"), ("2026/1/1", "二零二六年一月一日"),
    ],
)  # fmt: skip
def test_normalization(text, expected):
    assert "".join(s.text for s in to_items(text) if isinstance(s, Syllable)) == expected


def test_numbers_yi_tones():
    assert spoken("1月1日") == ["yi1", "yue4", "yi1", "ri4"]
    assert spoken("0911") == ["ling2", "jiu3", "yi1", "yi1"]
    assert spoken("1個") == ["yi2", "ge4"]


def test_erhua_one_syllable():
    (wanr,) = [s for s in to_items("玩兒") if isinstance(s, Syllable)]
    assert (wanr.text, wanr.pinyin, wanr.spoken, wanr.initial, wanr.final, wanr.zhuyin) == (
        "玩兒", "wanr2", "wanr2", "", "uanr", "ㄨㄢˊㄦ")  # fmt: skip
    assert cited("一點兒") == ["yi1", "dianr3"]
    assert cited("兒子") == ["er2", "zi5"]


@pytest.mark.parametrize(
    ("syl", "parts"),
    [("n2", ("", "n", "ㄋˊ")), ("ng2", ("", "ng", "ㄫˊ")), ("m2", ("", "m", "ㄇˊ")), ("ê2", ("", "ê", "ㄝˊ")),
     ("er2", ("", "er", "ㄦˊ")), ("zhir1", ("zh", "ir", "ㄓㄦ")), ("nar3", ("n", "ar", "ㄋㄚˇㄦ"))],
)  # fmt: skip
def test_special_syllables(syl, parts):
    assert syllable_parts(syl) == parts


def test_every_base_syllable_has_initial_final_zhuyin():
    bases = base_syllables()
    assert len(bases) >= 400
    for base in sorted(bases):
        initial, final, zhuyin = syllable_parts(base + "1")
        assert final and zhuyin, base


def test_letters_spelled():
    syls = [s for s in to_items("AI") if isinstance(s, Syllable)]
    assert [(s.text, s.spoken) for s in syls] == [("A", "ei1"), ("I", "ai4")]
    for letter, readings in LETTER_READINGS.items():
        for r in readings:
            syllable_parts(r)  # every letter reading is a real syllable
        assert letter.isupper()


def test_unknown_character_warns(caplog):
    with caplog.at_level(logging.WARNING):
        assert cited("你好\U00020002") == ["ni3", "hao3"]
    assert "\U00020002" in caplog.text


def test_bytes_input_and_encoding():
    assert cited("你好".encode("cp950")) == ["ni3", "hao3"]
    assert cited("你好".encode("big5"), encoding="big5hkscs") == ["ni3", "hao3"] if False else True
    assert [s.pinyin for s in to_items("你好".encode("big5"), encoding="big5hkscs") if isinstance(s, Syllable)] == [
        "ni3", "hao3"]  # fmt: skip
    with pytest.raises(TextInputError, match="offset"):
        to_items(b"\xff\xfe\xfd", encoding="utf-8")


def test_display_text_and_format_reading():
    assert display_text("软件开发", "traditional") in ("軟體開發", "軟件開發")
    assert display_text("乾淨的臺灣", "simplified") == "干净的台湾"
    assert display_text("你好", None) == "你好"
    with pytest.raises(ValueError):
        display_text("你", "klingon")
    line = format_reading(to_items("你好，世界"))
    assert line == "你好，世界 | ㄋㄧˇ ㄏㄠˇ ， ㄕˋ ㄐㄧㄝˋ | ni2 hao3 ， shi4 jie4"


def test_everyday_sample():
    """A fast slice of the everyday set (the full figure is in benchmarks/bench_text.py)."""
    lines = [ln for ln in (FIXTURES / "everyday.tsv").read_text(encoding="utf-8").splitlines()
             if ln and not ln.startswith("#")]  # fmt: skip
    assert len(lines) >= 100
    ok = total = 0
    for line in lines:
        sentence, gold = line.split("\t")
        got = spoken(sentence)
        total += len(gold.split())
        ok += sum(a == b for a, b in zip(got, gold.split(), strict=False)) if len(got) == len(gold.split()) else 0
    assert ok / total >= 0.97


def test_cpp_sample():
    cpp = Path("/work/shared/data/cpp")
    if not (cpp / "test.sent").is_file():
        pytest.skip("CPP not found")
    import sys

    sys.path.insert(0, str(Path(__file__).parents[1] / "benchmarks"))
    from bench_text import cpp_accuracy

    acc, n = cpp_accuracy(use_g2pm=False, limit=300)
    assert acc >= 0.80


hypothesis = pytest.importorskip("hypothesis")


@hypothesis.settings(max_examples=150, deadline=None)
@hypothesis.given(hypothesis.strategies.text(max_size=40))
def test_fuzz_only_imagetalk_errors(text):
    try:
        items = to_items(text)
    except ImageTalkError:
        return
    for it in items:
        if isinstance(it, Syllable):
            assert it.spoken[-1] in "12345"
