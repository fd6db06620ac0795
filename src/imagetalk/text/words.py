"""Words of a Han run, cut the way jieba cuts them, without loading jieba for short texts.

Words matter three times: third-tone sandhi works inside a word first, an r-suffix 兒
joins a syllable of its own word, and every :class:`~imagetalk.types.Syllable` names
its word. jieba decides them (its dictionary, no HMM). Loading that dictionary takes
about 0.8 s and 100 MB, far more than reading a short text costs. So a process first
cuts with jieba's own algorithm (the graph of dictionary words in the run and the best
route through it by word frequency: ``Tokenizer.get_DAG`` and ``calc``) on an index of
the same dictionary file, memory-mapped and searched by bisection, so that a look-up
reads a few pages. The words are jieba's, exactly; ``tests/test_text_words.py``
compares the two on every fixture sentence and on CPP sentences.

The index is built once per jieba dictionary file into the cache folder (about 1 s)
and rebuilt when that file changes. Once a process has cut :data:`INDEX_BUDGET_CHARS`
characters this way, the index has cost about what loading jieba costs, and jieba
takes over: the words stay the same, each character is only cheaper.
"""

from __future__ import annotations

import array
import functools
import importlib.util
import logging
import math
import mmap
import os
import struct
import tempfile
from pathlib import Path

__all__ = ["cut", "is_word", "INDEX_BUDGET_CHARS"]

_log = logging.getLogger(__name__)

#: Characters a process cuts with the index before it loads jieba. Measured on the CPP
#: and everyday sentences (277,000 characters): the index takes about 26 us a character,
#: jieba 10 us once loaded, and loading it about 0.8 s; so after 50,000 characters the
#: index has spent what jieba's loading would have (and never more than twice the best).
INDEX_BUDGET_CHARS = 50_000

_MAGIC = b"ITWORDS1"
# magic, dictionary size (bytes), dictionary mtime (ns), word count, sum of all frequencies
_HEADER = struct.Struct("<8sQQQQ")
_INDEX_NAME = "jieba_words.idx"


def _cache_dir() -> Path:
    # The same folder as the neural voice's download (speech.neural.cache_dir), which this
    # stage may not import.
    if os.environ.get("IMAGETALK_CACHE"):
        return Path(os.environ["IMAGETALK_CACHE"]).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "imagetalk"


def _dictionary_path() -> Path:
    """jieba's default dictionary, found without importing jieba."""
    spec = importlib.util.find_spec("jieba")
    if spec is None or spec.origin is None:
        raise OSError("jieba is not installed")
    return Path(spec.origin).with_name("dict.txt")


class _Index:
    """jieba's dictionary sorted by UTF-8 bytes, memory-mapped: word -> frequency.

    Layout after the header: ``count + 1`` uint32 word offsets, ``count`` uint32
    frequencies, then the words back to back.
    """

    def __init__(self, path: Path) -> None:
        with open(path, "rb") as f:
            self._mm = mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ)
        magic, self.source_size, self.source_mtime_ns, n, self.total = _HEADER.unpack_from(self._mm)
        if magic != _MAGIC or len(self._mm) < _HEADER.size + 8 * n + 4:
            raise ValueError(f"{path} is not a word index")
        view = memoryview(self._mm)
        start = _HEADER.size
        self._offsets = view[start : start + 4 * (n + 1)].cast("I")
        self._freqs = view[start + 4 * (n + 1) : start + 4 * (2 * n + 1)].cast("I")
        self._words_at = start + 4 * (2 * n + 1)
        self._count = n
        self.log_total = math.log(self.total) if self.total else 0.0

    def freq(self, word: str) -> int | None:
        """jieba's ``FREQ.get(word)``: the frequency of a word, 0 for a prefix of a word
        only, None for neither."""
        key = word.encode("utf-8")
        mm, off, base = self._mm, self._offsets, self._words_at
        lo, hi = 0, self._count
        while lo < hi:
            mid = (lo + hi) // 2
            if mm[base + off[mid] : base + off[mid + 1]] < key:
                lo = mid + 1
            else:
                hi = mid
        if lo == self._count:
            return None
        found = mm[base + off[lo] : base + off[lo + 1]]
        if found == key:
            return self._freqs[lo]
        return 0 if found.startswith(key) else None


def _build(source: Path, target: Path) -> None:
    """Write the index of ``source`` (read as jieba's ``gen_pfdict`` reads it) to ``target``."""
    stat = source.stat()
    freqs: dict[bytes, int] = {}
    total = 0
    with open(source, "rb") as f:
        for line in f:
            word, freq = line.strip().decode("utf-8").split(" ")[:2]
            freqs[word.encode("utf-8")] = int(freq)  # a repeated word: the last line counts
            total += int(freq)  # ... and every line adds to the total, as in jieba
    words = sorted(freqs)
    offsets = array.array("I", [0])
    position = 0
    for w in words:
        position += len(w)
        offsets.append(position)
    values = array.array("I", (freqs[w] for w in words))
    if offsets.itemsize != 4:
        raise OSError("no 32-bit unsigned array type")
    target.parent.mkdir(parents=True, exist_ok=True)
    handle, name = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=".part")
    try:
        with os.fdopen(handle, "wb") as out:
            out.write(_HEADER.pack(_MAGIC, stat.st_size, stat.st_mtime_ns, len(words), total))
            out.write(offsets.tobytes())
            out.write(values.tobytes())
            out.write(b"".join(words))
        os.replace(name, target)  # other processes see the old index or the whole new one
    except BaseException:
        os.unlink(name)
        raise


@functools.lru_cache(maxsize=1)
def _index() -> _Index | None:
    """The index of jieba's dictionary, built first if missing or stale; None if it
    cannot be had (then jieba itself is used)."""
    try:
        source = _dictionary_path()
        stat = source.stat()
        target = _cache_dir() / _INDEX_NAME
        try:
            index = _Index(target)
            if (index.source_size, index.source_mtime_ns) == (stat.st_size, stat.st_mtime_ns):
                return index
        except (OSError, ValueError):
            pass
        _build(source, target)
        return _Index(target)
    except (OSError, ValueError, OverflowError) as error:
        _log.debug("no word index (%s); jieba cuts all words", error)
        return None


@functools.lru_cache(maxsize=1)
def _jieba():
    import jieba

    jieba.setLogLevel(60)
    jieba.initialize()
    return jieba.dt


def _jieba_loaded() -> bool:
    return _jieba.cache_info().currsize > 0


_index_chars = 0  # characters cut with the index in this process


def _cut_by_index() -> _Index | None:
    """The index if it should cut the next run (jieba not loaded, budget left)."""
    if _jieba_loaded() or _index_chars > INDEX_BUDGET_CHARS:
        return None
    return _index()


def _jieba_han(ch: str) -> bool:
    # jieba's re_han_default for the characters a Han run can hold; any other character
    # (〇, extension A and beyond, compatibility ideographs) is a word of its own.
    return "\u4e00" <= ch <= "\u9fd5"


def _route(index: _Index, block: str) -> list[str]:
    """jieba's ``__cut_DAG_NO_HMM`` of a block of its Han characters, on the index."""
    n = len(block)
    found: dict[tuple[int, int], int] = {}
    graph: list[list[int]] = []
    for k in range(n):
        ends = []
        i = k
        while i < n and (f := index.freq(block[k : i + 1])) is not None:
            if f:
                ends.append(i)
                found[k, i] = f
            i += 1
        graph.append(ends or [k])
    log_total = index.log_total
    route: list[tuple[float, int]] = [(0, 0)] * (n + 1)
    for k in range(n - 1, -1, -1):
        # The same expression as jieba's calc, so that ties and rounding fall the same way.
        route[k] = max((math.log(found.get((k, x)) or 1) - log_total + route[x + 1][0], x) for x in graph[k])
    words = []
    k = 0
    while k < n:
        end = route[k][1] + 1
        words.append(block[k:end])
        k = end
    return words


def _cut_with_index(index: _Index, run: str) -> list[str]:
    words: list[str] = []
    start = 0
    for i, ch in enumerate(run):
        if not _jieba_han(ch):
            if start < i:
                words.extend(_route(index, run[start:i]))
            words.append(ch)
            start = i + 1
    if start < len(run):
        words.extend(_route(index, run[start:]))
    return words


def cut(run: str) -> list[str]:
    """The words of a Han run, as ``jieba.lcut(run, HMM=False)`` gives them.

    Parameters
    ----------
    run : str
        Han characters only (no Latin letters, digits or spaces), Simplified.

    Returns
    -------
    list of str
        Words that join to ``run``.

    >>> cut("我们去展览馆")
    ['我们', '去', '展览馆']
    """
    global _index_chars
    index = _cut_by_index()
    if index is None:
        return _jieba().lcut(run, HMM=False)
    _index_chars += len(run)
    return _cut_with_index(index, run)


def is_word(text: str) -> bool:
    """Whether jieba's dictionary has ``text`` as a word (frequency above 0).

    >>> is_word("老虎"), is_word("小老")
    (True, False)
    """
    index = None if _jieba_loaded() else _index()
    if index is None:
        return _jieba().FREQ.get(text, 0) > 0
    return (index.freq(text) or 0) > 0
