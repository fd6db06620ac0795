"""Words without jieba's dictionary in memory: the index cuts exactly as jieba does."""

from __future__ import annotations

import re
import struct
from pathlib import Path

import pytest

from imagetalk.text import words
from imagetalk.text.syllables import _HAN_RE, _simplified

FIXTURES = Path(__file__).parent / "fixtures" / "text"
_RUN_RE = re.compile(_HAN_RE.pattern + "+")
# Characters jieba treats outside its Han class (〇, extension A, compatibility, extension B),
# unknown characters, single characters, long compounds.
EDGE_RUNS = ["〇", "二〇二四年", "㐀的", "的㐀㐁的", "﨑玉", "𠀀𠀁", "我𠀀你", "龢", "的", "中华人民共和国万岁",
             "研究生命起源", "结婚的和尚未结婚的", "南京市长江大桥"]  # fmt: skip


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    """A cache folder with an index built into it (once: building takes about a second)."""
    folder = tmp_path_factory.mktemp("cache")
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("IMAGETALK_CACHE", str(folder))
        words._index.cache_clear()
        assert words._index() is not None and (folder / words._INDEX_NAME).is_file()
    words._index.cache_clear()
    return folder


@pytest.fixture
def index(cache, monkeypatch):
    """The index in ``cache``, opened afresh."""
    monkeypatch.setenv("IMAGETALK_CACHE", str(cache))
    words._index.cache_clear()
    yield words._index()
    words._index.cache_clear()


@pytest.fixture(scope="module")
def jieba_tokenizer():
    return words._jieba()


def _fixture_runs() -> list[str]:
    runs = []
    for name in ("everyday.tsv", "everyday_polyphones.tsv"):
        for line in (FIXTURES / name).read_text(encoding="utf-8").splitlines():
            if not line.startswith("#"):
                runs.extend(_simplified(r) for r in _RUN_RE.findall(line.split("\t")[0].replace("\u2581", "")))
    return runs


def test_index_cuts_every_fixture_run_as_jieba_does(index, jieba_tokenizer):
    runs = _fixture_runs() + EDGE_RUNS
    assert len(runs) > 250
    for run in runs:
        assert words._cut_with_index(index, run) == jieba_tokenizer.lcut(run, HMM=False), run


def test_index_has_jiebas_frequencies(index, jieba_tokenizer):
    freq = jieba_tokenizer.FREQ
    assert index.total == jieba_tokenizer.total
    sample = list(freq)[::97]  # words and their prefixes (jieba stores prefixes with 0)
    assert all(index.freq(w) == freq[w] for w in sample)
    assert index.freq("的的的的的的") is None and "的的的的的的" not in freq
    for text in ("老虎", "小老", "展览", "很好", "龢"):
        assert words.is_word(text) == (freq.get(text, 0) > 0)


def test_a_stale_index_is_rebuilt(index, cache):
    path = cache / words._INDEX_NAME
    data = bytearray(path.read_bytes())
    struct.pack_into("<Q", data, 16, 12345)  # another dictionary's mtime
    path.write_bytes(bytes(data))
    words._index.cache_clear()
    again = words._index()
    assert again is not None and again.source_mtime_ns != 12345
    assert words._cut_with_index(again, "我们去展览馆") == ["我们", "去", "展览馆"]


def test_jieba_takes_over_after_the_budget(index, jieba_tokenizer, monkeypatch):
    assert words._cut_by_index() is None  # jieba is loaded (the fixture): it cuts
    monkeypatch.setattr(words, "_jieba_loaded", lambda: False)  # as in a fresh process
    monkeypatch.setattr(words, "_index_chars", 0)
    monkeypatch.setattr(words, "INDEX_BUDGET_CHARS", 5)
    assert words._cut_by_index() is index
    assert words.cut("我们去展览馆") == ["我们", "去", "展览馆"]  # 6 characters, by the index
    assert words._index_chars == 6 and words._cut_by_index() is None  # over budget: jieba from now on


def test_no_index_falls_back_to_jieba(monkeypatch, tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    monkeypatch.setenv("IMAGETALK_CACHE", str(blocker))  # the index cannot be written
    words._index.cache_clear()
    try:
        assert words._index() is None
        assert words.cut("我们去展览馆") == ["我们", "去", "展览馆"]
    finally:
        words._index.cache_clear()
