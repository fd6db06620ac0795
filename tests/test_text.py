"""Tests for the text stage: decoding, syllables, pauses, numbers, zhuyin."""

from __future__ import annotations

from pathlib import Path

import pytest

from imagetalk.errors import SettingsError, TextInputError
from imagetalk.text import decode_text, read_number, skipped_characters, to_items, to_zhuyin
from imagetalk.text.syllables import _analyze
from imagetalk.types import Pause, Syllable

CPP_DIR = Path("/work/shared/data/cpp")


def syllables(text: str) -> list[Syllable]:
    return [it for it in to_items(text) if isinstance(it, Syllable)]


def readings(text: str) -> list[str]:
    return [s.pinyin for s in syllables(text)]


def pauses(text: str) -> list[tuple[str, float]]:
    return [(it.text, it.seconds) for it in to_items(text) if isinstance(it, Pause)]


# ----------------------------------------------------------------------------- syllables


def test_ni_hao_fields():
    ni, hao = to_items("你好")
    assert ni == Syllable("你", "ni3", "ni2", "n", "i", "ㄋㄧˇ", "你好")
    assert (hao.text, hao.pinyin, hao.initial, hao.final, hao.zhuyin) == ("好", "hao3", "h", "ao", "ㄏㄠˇ")


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("銀行", ["yin2", "hang2"]),
        ("银行", ["yin2", "hang2"]),
        ("長江", ["chang2", "jiang1"]),
        ("长江", ["chang2", "jiang1"]),
        ("樂器", ["yue4", "qi4"]),
        ("音樂", ["yin1", "yue4"]),
        ("快樂", ["kuai4", "le4"]),
    ],
)
def test_polyphones_traditional_and_simplified(text, expected):
    syls = syllables(text)
    assert [s.pinyin for s in syls] == expected
    assert "".join(s.text for s in syls) == text  # Traditional stays Traditional
    assert all(s.word == text for s in syls)


def test_lv_final_v():
    (lv,) = syllables("綠")
    assert (lv.pinyin, lv.initial, lv.final, lv.zhuyin) == ("lv4", "l", "v", "ㄌㄩˋ")


@pytest.mark.parametrize(
    ("text", "initial", "final"),
    [("句", "j", "v"), ("魚", "", "v"), ("五", "", "u"), ("衣", "", "i"), ("知", "zh", "i"),
     ("有", "", "iou"), ("對", "d", "uei"), ("滾", "g", "uen")],
)  # fmt: skip
def test_strict_initials_finals(text, initial, final):
    (s,) = syllables(text)
    assert (s.initial, s.final) == (initial, final)


def test_neutral_tone_de():
    wo, de = syllables("我的")
    assert (de.pinyin, de.zhuyin) == ("de5", "˙ㄉㄜ")
    assert wo.pinyin == "wo3"


def test_spoken_follows_sandhi():
    syls = syllables("我們一起去不去")
    assert [s.pinyin for s in syls] == ["wo3", "men5", "yi1", "qi3", "qu4", "bu4", "qu4"]
    assert [s.spoken for s in syls] == ["wo3", "men5", "yi4", "qi3", "qu4", "bu5", "qu4"]


def test_yi_bu_keep_citation_tones():
    assert readings("一百") == ["yi1", "bai3"]
    assert readings("不要") == ["bu4", "yao4"]


def test_interjections_graceful():
    en, mu = syllables("嗯呣")
    assert (en.pinyin, en.initial, en.final, en.zhuyin) == ("n2", "", "n", "ㄋˊ")
    assert (mu.pinyin, mu.initial, mu.final) == ("m2", "", "m")
    for s in syllables("呒嘸唔哼噷欸"):
        assert s.pinyin[-1] in "12345"
        assert to_zhuyin(s.pinyin) == s.zhuyin


def test_erhua_joins_but_er_as_child_stays():
    (nar,) = syllables("哪兒")
    assert (nar.text, nar.pinyin, nar.final, nar.zhuyin) == ("哪兒", "nar3", "ar", "ㄋㄚˇㄦ")
    assert readings("女兒") == ["nv3", "er2"]


def test_sun_yat_sen_sentence():
    text = "你好，我是孫中山。歡迎來到台灣。"
    items = to_items(text)
    syls = [it for it in items if isinstance(it, Syllable)]
    # 13 Han characters: 2 + 5 + 6 (the brief said 12; it miscounted).
    assert len(syls) == 13
    assert "".join(s.text for s in syls) == "你好我是孫中山歡迎來到台灣"
    assert [s.pinyin for s in syls] == [
        "ni3", "hao3", "wo3", "shi4", "sun1", "zhong1", "shan1",
        "huan1", "ying2", "lai2", "dao4", "tai2", "wan1",
    ]  # fmt: skip
    assert items[2] == Pause("，", 0.25)
    assert items[8] == Pause("。", 0.45)
    assert len(items) == 15  # the final 。 is dropped


# ----------------------------------------------------------------------------- pauses


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("你，好", [("，", 0.25)]),
        ("你、好", [("、", 0.25)]),
        ("你,好", [(",", 0.25)]),
        ("你；好", [("；", 0.25)]),
        ("你：好", [("：", 0.25)]),
        ("你:好", [(":", 0.25)]),
        ("你︰好", [("︰", 0.25)]),
        ("你﹐好", [("﹐", 0.25)]),
        ("你。好", [("。", 0.45)]),
        ("你.好", [(".", 0.45)]),
        ("你？好", [("？", 0.5)]),
        ("你!好", [("!", 0.5)]),
        ("你……好", [("……", 0.6)]),
        ("你...好", [("...", 0.6)]),
        ("你…好", [("…", 0.6)]),
        ("你\n好", [("\n", 0.5)]),
        ("你\r\n好", [("\n", 0.5)]),
    ],
)
def test_pause_lengths(text, expected):
    assert pauses(text) == expected
    assert len(to_items(text)) == 3


def test_pauses_merge_keep_longest():
    assert pauses("真的嗎？！\n\n好，。好") == [("？！\n\n", 0.5), ("，。", 0.45)]
    assert pauses("好，「」 😀 。好") == [("，。", 0.45)]
    assert pauses("好，」「好") == [("，", 0.25)]


def test_no_leading_or_trailing_pause_and_quotes_ignored():
    items = to_items("。，「你好」《書》（括號）(x)“引”『號』！？")
    assert isinstance(items[0], Syllable) and isinstance(items[-1], Syllable)
    assert not any(isinstance(it, Pause) for it in items)
    assert "".join(it.text for it in items) == "你好書括號x引號"  # x is spelled (ai2 ke4 si5)


def test_emoji_skipped_but_collected_latin_spoken():
    assert readings("我😀愛abc你") == ["wo3", "ai4", "ei1", "bi4", "xi1", "ni3"]
    assert skipped_characters("我😀愛abc你") == ("😀",)
    assert readings("我愛ABC") == ["wo3", "ai4", "ei1", "bi4", "xi1"]


@pytest.mark.parametrize("text", ["", "   ", "\n\t\u3000"])
def test_empty_text(text):
    with pytest.raises(TextInputError, match="empty"):
        to_items(text)


@pytest.mark.parametrize("text", ["，。！？……", "#@", "😀😀", "「」", "\U00020002"])
def test_nothing_speakable(text):
    with pytest.raises(TextInputError, match="nothing speakable"):
        to_items(text)


# ----------------------------------------------------------------------------- numbers


@pytest.mark.parametrize(
    ("number", "after", "expected"),
    [
        ("0", "", "零"), ("7", "", "七"), ("10", "", "十"), ("15", "", "十五"), ("20", "", "二十"),
        ("110", "", "一百一十"), ("123", "", "一百二十三"), ("101", "", "一百零一"),
        ("1001", "", "一千零一"), ("1010", "", "一千零一十"), ("10000", "", "一萬"),
        ("100010", "", "十萬零一十"), ("20305", "", "兩萬零三百零五"),
        ("100000000", "", "一億"), ("100,000,001", "", "一億零一"), ("1,000", "", "一千"),
        ("3.14", "", "三點一四"), ("3.5", "", "三點五"), ("0.05", "", "零點零五"),
        ("50%", "", "百分之五十"), ("2024", "年", "二零二四"), ("2024", "", "兩千零二十四"),
        ("0912345678", "", "零九一二三四五六七八"), ("13812345678", "", "一三八一二三四五六七八"),
        ("1500000", "", "一百五十萬"),
    ],
)  # fmt: skip
def test_read_number(number, after, expected):
    assert read_number(number, after) == expected


def test_numbers_in_text():
    assert [s.text for s in syllables("123")] == list("一百二十三")
    assert [s.text for s in syllables("3.5")] == list("三點五")
    s2024 = syllables("2024年")
    assert [s.text for s in s2024] == list("二零二四年")
    assert [s.pinyin for s in s2024] == ["er4", "ling2", "er4", "si4", "nian2"]
    assert pauses("有3.5公斤。好") == [("。", 0.45)]


def test_full_width_nfkc():
    assert [s.text for s in syllables("ab１２")] == ["a", "b", "十", "二"]
    assert [s.pinyin for s in syllables("ＡＢ")] == ["ei1", "bi4"]
    assert skipped_characters("ａｂ１２") == ()
    assert [s.text for s in syllables("ａｂ")] == ["ａ", "ｂ"]  # shown as typed, read as a b
    assert readings("３．５") == ["san1", "dian3", "wu3"]
    assert pauses("你！好？") == [("！", 0.5)]


# ----------------------------------------------------------------------------- zhuyin


@pytest.mark.parametrize(
    ("pinyin", "zhuyin"),
    [("ma1", "ㄇㄚ"), ("ma2", "ㄇㄚˊ"), ("ma3", "ㄇㄚˇ"), ("ma4", "ㄇㄚˋ"), ("men5", "˙ㄇㄣ"),
     ("zhi1", "ㄓ"), ("si4", "ㄙˋ"), ("ri4", "ㄖˋ"), ("ji1", "ㄐㄧ"), ("ju4", "ㄐㄩˋ"), ("lv4", "ㄌㄩˋ"),
     ("lu:4", "ㄌㄩˋ"), ("nüe4", "ㄋㄩㄝˋ"), ("yu2", "ㄩˊ"), ("yuan2", "ㄩㄢˊ"), ("yun2", "ㄩㄣˊ"),
     ("wu3", "ㄨˇ"), ("yi1", "ㄧ"), ("you3", "ㄧㄡˇ"), ("liu2", "ㄌㄧㄡˊ"), ("gui4", "ㄍㄨㄟˋ"),
     ("wen2", "ㄨㄣˊ"), ("weng1", "ㄨㄥ"), ("xiong2", "ㄒㄩㄥˊ"), ("zhong1", "ㄓㄨㄥ"), ("bo2", "ㄅㄛˊ"),
     ("er2", "ㄦˊ"), ("en1", "ㄣ"), ("yo1", "ㄧㄛ"), ("ma", "ㄇㄚ"), ("MA3", "ㄇㄚˇ")],
)  # fmt: skip
def test_to_zhuyin(pinyin, zhuyin):
    assert to_zhuyin(pinyin) == zhuyin


@pytest.mark.parametrize("bad", ["", "xyz1", "bv1", "zhv3", "q1", "ma0", "ma12", "1"])
def test_to_zhuyin_rejects_non_syllables(bad):
    with pytest.raises(ValueError):
        to_zhuyin(bad)


def test_to_zhuyin_agrees_with_pypinyin():
    """Every reading in pypinyin's dictionary: same symbols, dot moved to the front."""
    from pypinyin import Style, pinyin
    from pypinyin.pinyin_dict import pinyin_dict

    checked = set()
    for cp in pinyin_dict:
        ch = chr(cp)
        t3 = pinyin(ch, style=Style.TONE3, heteronym=True, neutral_tone_with_five=True, strict=True)[0]
        bopo = pinyin(ch, style=Style.BOPOMOFO, heteronym=True, strict=True)[0]
        for r, b in zip(t3, bopo, strict=True):
            base = r.rstrip("12345")
            if r in checked or base in ("m", "n", "ng", "hm", "hng", "wong"):
                continue  # pypinyin's Bopomofo is broken for syllabic nasals
            checked.add(r)
            assert to_zhuyin(r) == ("˙" + b[:-1] if b.endswith("˙") else b), r
    assert len(checked) > 1000


# ----------------------------------------------------------------------------- decoding


SENTENCE = "你好，我是孫中山。歡迎來到台灣。碁銹裏墻恒粧嫺€"


def test_decode_big5_cp950():
    data = SENTENCE.encode("cp950")
    with pytest.raises(UnicodeDecodeError):
        data.decode("utf-8")
    assert decode_text(data) == SENTENCE
    assert len(syllables(decode_text(data))) == 20


def test_decode_big5hkscs_fallback():
    text = "香港𥄫嘅"
    data = text.encode("big5hkscs")
    with pytest.raises(UnicodeDecodeError):
        data.decode("cp950")
    assert decode_text(data) == text


def test_decode_utf8_with_and_without_bom():
    assert decode_text(b"\xef\xbb\xbf" + SENTENCE.encode()) == SENTENCE
    assert decode_text(SENTENCE.encode()) == SENTENCE
    assert decode_text(b"\xef\xbb\xbf" + "你".encode(), encoding="utf-8") == "你"
    assert decode_text("你好".encode("utf-16")) == "你好"
    assert decode_text(b"") == ""


def test_decode_forced_encoding():
    assert decode_text(SENTENCE.encode("cp950"), encoding="cp950") == SENTENCE
    assert decode_text("孫中山".encode("big5"), encoding="big5hkscs") == "孫中山"
    with pytest.raises(TextInputError, match=r"offset 0.*--encoding"):
        decode_text("你好".encode("cp950"), encoding="utf-8")
    with pytest.raises(SettingsError, match="no-such-codec"):
        decode_text(b"abc", encoding="no-such-codec")


def test_decode_invalid_bytes_names_offset():
    data = "你好".encode() + b"\xff\xff\xff\x80"
    with pytest.raises(TextInputError, match=r"0xff at byte offset 6.*--encoding"):
        decode_text(data)


# ----------------------------------------------------------------------------- CPP benchmark


@pytest.mark.slow
@pytest.mark.parametrize(("use_g2pm", "minimum"), [(True, 0.95), (False, 0.875)])
def test_cpp_polyphone_benchmark(use_g2pm, minimum):
    """Reading of the one polyphonic target character per sentence, CPP test split (full run).

    The default, the g2pM hybrid, must reach the 95 % target (96.90 % measured);
    pypinyin with our overrides and rules alone (87.96 %) is guarded against regressions.
    """
    sent_path, label_path = CPP_DIR / "test.sent", CPP_DIR / "test.lb"
    if not (sent_path.is_file() and label_path.is_file()):
        pytest.skip(f"CPP benchmark not found in {CPP_DIR}")
    sentences = sent_path.read_text(encoding="utf-8").splitlines()
    labels = label_path.read_text(encoding="utf-8").splitlines()
    assert len(sentences) == len(labels) > 0
    correct = 0
    for raw, label in zip(sentences, labels, strict=True):
        target = raw.index("\u2581")
        plain = raw.replace("\u2581", "")
        gold = label.strip().replace("u:", "v").replace("ü", "v")
        items, _ = _analyze(plain, use_g2pm=use_g2pm)
        got = [it.pinyin for it, src in items if isinstance(it, Syllable) and src == target]
        correct += bool(got) and got[0] == gold
    accuracy = correct / len(sentences)
    print(f"\nCPP polyphone accuracy (g2pm={use_g2pm}): {accuracy:.4f} ({correct}/{len(sentences)})")
    assert accuracy >= minimum
