"""Long texts: chunked reading gives the same result as one piece, memory stays flat, caches are safe."""

from __future__ import annotations

import tracemalloc
from pathlib import Path

from imagetalk.text import polyphone, syllables, to_items
from imagetalk.text.syllables import _analyze, _run_plan
from imagetalk.types import Syllable

EVERYDAY = Path(__file__).parent / "fixtures" / "text" / "everyday.tsv"


def _everyday_text() -> str:
    lines = EVERYDAY.read_text(encoding="utf-8").splitlines()
    return "".join(ln.split("\t")[0] for ln in lines if ln and not ln.startswith("#"))


MIXED = (
    "2026年12月14日上午10:30，我花了NT$1,500買兩本書。他說：「好不好？」\n"
    "電話是0912-345-678！你看一看……這個USB很好用。我們一起去看電影吧。\r\n"
    "玩兒了一天，她長得很漂亮。。第2名是3.14%！"
)


def test_chunked_reading_equals_one_piece(monkeypatch):
    text = (_everyday_text() + MIXED) * 3
    chunked = _analyze(text)
    monkeypatch.setattr(syllables, "CHUNK_CHARS", 10**9)
    whole = _analyze(text)
    assert chunked == whole
    monkeypatch.setattr(syllables, "CHUNK_CHARS", 7)  # cut at every sentence end
    assert _analyze(text) == whole


def test_cut_only_after_sentence_end_before_han(monkeypatch):
    text = "一二三。。四五？6點！七八\n九" * 3
    monkeypatch.setattr(syllables, "CHUNK_CHARS", 1)
    pieces = list(syllables._chunks(text))
    assert len(pieces) > 3
    assert "".join(p for _, p in pieces) == text
    for (offset, piece), (nxt, _) in zip(pieces, pieces[1:], strict=False):
        assert offset + len(piece) == nxt
        assert piece[-1] in "。？！\n" and text[nxt] not in "。？！.!?\n0123456789"


def test_cached_runs_give_identical_items_each_time():
    text = "我的行李太重了。" * 5
    _run_plan.cache_clear()
    first = to_items(text)
    second = to_items(text)
    assert first == second
    assert _run_plan.cache_info().hits >= 4


def test_source_indices_survive_chunking(monkeypatch):
    monkeypatch.setattr(syllables, "CHUNK_CHARS", 5)
    text = "你好。世界！再見"
    items, _ = _analyze(text)
    for item, src in items:
        if isinstance(item, Syllable):
            assert text[src] == item.text


def test_intermediate_memory_does_not_grow_with_length():
    base = _everyday_text()
    _analyze(base)  # warm the caches: measure per-call memory only
    extra = []
    for length in (10_000, 100_000):
        text = (base * (length // len(base) + 1))[:length]
        tracemalloc.start()
        items = to_items(text)
        current, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        assert len(items) > length // 2
        extra.append(peak - current)  # everything beyond the output itself
        del items
    assert extra[1] < 3 * 1024 * 1024, extra  # about 0.5 MiB measured at 100k characters
    assert extra[1] < 4 * extra[0] + 512 * 1024, extra


def test_hybrid_keeps_phrases_rules_and_overrides():
    # Phrase matches, overrides and context rules are pypinyin's / ours whatever the model says.
    for text in ("我們一起去看電影吧。", "她長得很漂亮。", "我昨天没睡好。", "我的行李太重了。", "銀行在哪裡？"):
        plain = [s.pinyin for s in to_items(text, g2pm=False) if isinstance(s, Syllable)]
        hybrid = [s.pinyin for s in to_items(text) if isinstance(s, Syllable)]
        assert plain == hybrid, text


def test_hybrid_decides_polyphones_outside_phrases():
    # pypinyin alone reads these characters by their commonest reading; the model reads the context.
    for text, char, reading in (("衣服已經乾了。", "乾", "gan1"), ("他被選為班長。", "為", "wei2")):
        got = {s.text: s.pinyin for s in to_items(text) if isinstance(s, Syllable)}
        alone = {s.text: s.pinyin for s in to_items(text, g2pm=False) if isinstance(s, Syllable)}
        assert got[char] == reading, text
        assert alone[char] != reading, text


def test_model_is_asked_once_per_chunk_and_only_about_polyphones(monkeypatch):
    from imagetalk.text.g2pm import PolyphoneModel

    calls = []
    real = PolyphoneModel.predict

    def spy(self, runs, positions, top=3):
        calls.append((list(runs), [list(p) for p in positions]))
        return real(self, runs, positions, top)

    monkeypatch.setattr(PolyphoneModel, "predict", spy)
    polyphone._ANSWERS.clear()
    _run_plan.cache_clear()
    syllables._simplified.cache_clear()
    to_items("我看了書，他還在睡覺。中華人民共和國萬歲！")
    assert len(calls) == 1  # one batch for the whole chunk
    runs, positions = calls[0]
    # 中华人民共和国万岁 is all dictionary phrases: nothing for the model to decide, not asked.
    assert runs == ["我看了书", "他还在睡觉"]
    for run, pos in zip(runs, positions, strict=True):
        assert pos and all(len(polyphone.allowed_readings(run[i])) > 1 for i in pos)
    to_items("我看了書，他還在睡覺。")  # already asked: nothing more
    assert len(calls) == 1
