"""Tone sandhi: dictionary readings to the tones actually spoken.

Works on one clause (syllables between pauses) at a time, on these inputs per
syllable: the Simplified character, its citation reading, the index of its jieba
word, and its number kind (``""``, ``"d"`` digit string, ``"o"`` ordinal, ``"n"``
counted number). Rules, in this order:

* 一: yi1 alone, in 一月 and dates, at the end of a word or clause, in digit strings, ordinals and
  dates (第一, 一月, 十一, 一九九八); yi5 between a repeated verb (看一看, not 一個一個); else yi2
  before tone 4 (or a neutral syllable whose citation tone is 4), yi4 before 1-3.
* 不: bu5 between a repeated word (好不好, 是不是: A-not-A is unstressed); bu2
  before tone 4; else bu4.
* Third tone before third tone becomes second, cyclically: inside a jieba word
  first (三字詞 split 2+1 or 1+2 by the dictionary: 展覽館 zhan2 lan2 guan3,
  小老虎 xiao3 lao2 hu3), then across word boundaries left to right using the
  tones already changed (我很好 with 很好 as one word: wo3 hen2 hao3).
"""

from __future__ import annotations

import functools

from imagetalk.text.words import is_word

__all__ = ["apply_sandhi"]

_NUM_CHARS = set("零〇一二兩两三四五六七八九十百千万萬亿億兆")
_BIG_UNITS = set("百千万萬亿億")
# Words ending in 一 that are determiners, not numerals: 这一天 zhe4 yi4 tian1.
_DET_YI = {"这一", "那一", "每一", "哪一", "同一", "另一", "其一", "任一"}


def _tone(r: str) -> str:
    return r[-1] if r else ""


def _yi(chars: list[str], cite: list[str], words: list[int], kinds: list[str], i: int) -> str:
    n = len(chars)
    nxt = i + 1 if i + 1 < n else None
    prev = i - 1 if i > 0 else None
    if kinds[i] in ("d", "o"):
        return "yi1"
    if nxt is not None and chars[nxt] == "月":
        return "yi1"  # 一月 January (一个月 has 个 between)
    if prev is not None and nxt is not None and chars[prev] == "月" and chars[nxt] in "日号":
        return "yi1"  # 一月一日
    if prev is not None and chars[prev] == "第":
        return "yi1"
    if nxt is None:
        return "yi1"
    # 看一看: same character both sides, in one breath; but not 一個一個 (一X一X: the
    # first X is a measure word counted by its own 一, not a repeated verb).
    if (prev is not None and chars[prev] == chars[nxt] and chars[nxt] not in _NUM_CHARS
            and not (prev > 0 and chars[prev - 1] == "一")):
        return "yi5"
    if chars[nxt] in _NUM_CHARS and chars[nxt] not in _BIG_UNITS and chars[nxt] not in "两兩":
        return "yi1"  # counting or digit string: 一二三, 一九九八
    if prev is not None and chars[prev] in "十零" and kinds[i] == "n":
        return "yi1"  # 十一, 一百零一
    if prev is not None and chars[prev] in _NUM_CHARS and chars[prev] not in "一" and chars[nxt] not in _BIG_UNITS:
        return "yi1"  # 二十一 and the like
    word_end = words[nxt] != words[i]
    if word_end and prev is not None and words[prev] == words[i]:
        word = "".join(chars[j] for j in range(n) if words[j] == words[i])
        if word not in _DET_YI and not word.endswith(tuple(_DET_YI)):
            return "yi1"  # 统一, 唯一, 万一 before another word
    t = _tone(cite[nxt])
    if t == "5":
        t = _citation_tone(chars[nxt])
    if t == "4":
        return "yi2"
    if t in ("1", "2", "3"):
        return "yi4"
    return "yi1"


@functools.lru_cache(maxsize=8192)
def _citation_tone(char: str) -> str:
    from imagetalk.text.polyphone import allowed_readings

    readings = [r for r in allowed_readings(char) if not r.endswith("5")]
    return readings[0][-1] if readings else "5"


def _bu(chars: list[str], cite: list[str], i: int) -> str:
    n = len(chars)
    if i + 1 >= n:
        return "bu4"
    if i > 0 and chars[i - 1] == chars[i + 1]:
        return "bu5"
    t = _tone(cite[i + 1])
    if t == "5":
        t = _citation_tone(chars[i + 1])
    return "bu2" if t == "4" else "bu4"


def _three_three(spoken: list[str], idx: list[int]) -> None:
    """T3 T3 -> T2 T3 over the syllables ``idx``, left to right (cyclic, uses new tones)."""
    for a, b in zip(idx, idx[1:], strict=False):
        if spoken[a].endswith("3") and spoken[b].endswith("3"):
            spoken[a] = spoken[a][:-1] + "2"


def _word_sandhi(chars: list[str], spoken: list[str], idx: list[int]) -> None:
    """Third-tone sandhi inside one word, following its internal structure."""
    if len(idx) == 3:
        left = chars[idx[0]] + chars[idx[1]]
        right = chars[idx[1]] + chars[idx[2]]
        # 1+2 (小|老虎) when only the right pair is a word; else 2+1 (展览|馆).
        if is_word(right) and not is_word(left):
            _three_three(spoken, idx[1:])
            _three_three(spoken, idx[:2])
            return
        _three_three(spoken, idx[:2])
        _three_three(spoken, idx[1:])
        return
    if len(idx) > 3:  # long words: feet of two, left to right
        for k in range(0, len(idx), 2):
            _three_three(spoken, idx[k : k + 2])
        _three_three(spoken, idx)
        return
    _three_three(spoken, idx)


def apply_sandhi(chars: list[str], cite: list[str], words: list[int], kinds: list[str]) -> list[str]:
    """Spoken readings of one clause.

    Parameters
    ----------
    chars : list of str
        Simplified character (or letter) of each syllable.
    cite : list of str
        Citation TONE3 readings (一 is yi1, 不 is bu4).
    words : list of int
        Word index of each syllable; equal neighbours are one word.
    kinds : list of str
        Number kind of each syllable (``""``, ``"d"``, ``"o"``, ``"n"``).

    Returns
    -------
    list of str
        The spoken TONE3 reading of each syllable.
    """
    spoken = list(cite)
    for i, ch in enumerate(chars):
        if ch == "一" and cite[i] == "yi1":
            spoken[i] = _yi(chars, cite, words, kinds, i)
        elif ch == "不" and cite[i] == "bu4":
            spoken[i] = _bu(chars, cite, i)
    # Inside words first, then across word boundaries from right to left, so that an
    # adverb or pronoun leans on what follows: [电影][很好看] -> ying3 hen2 hao3.
    starts = [0] + [i for i in range(1, len(chars)) if words[i] != words[i - 1]]
    for a, b in zip(starts, starts[1:] + [len(chars)], strict=True):
        _word_sandhi(chars, spoken, list(range(a, b)))
    for b in reversed(starts[1:]):
        _three_three(spoken, [b - 1, b])
    return spoken
