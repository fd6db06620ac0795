"""Chinese text to syllables and pauses: the one pronunciation voice and lips follow.

Steps: decode bytes; fold full-width and compatibility forms (NFKC, per character
so the original characters stay for display); read numbers, dates, times, money
, phone numbers and units as Chinese characters; convert each Han run to Simplified
with OpenCC ``tw2s`` one character for one character; choose each character's reading
(:mod:`imagetalk.text.polyphone`, restricted to the original character's); cut words
(:mod:`imagetalk.text.words`); join r-suffixes (玩兒 -> wanr2); read English words and
acronyms (:mod:`imagetalk.text.english`); tone sandhi per clause; punctuation to pauses.
"""

from __future__ import annotations

import functools
import logging
import re
import unicodedata
from collections.abc import Iterator
from dataclasses import dataclass

from imagetalk.errors import TextInputError
from imagetalk.text.decode import decode_text
from imagetalk.text.english import WORD_JOINERS, read_word
from imagetalk.text.normalize import spell_numbers
from imagetalk.text.polyphone import prefetch, read_run
from imagetalk.text.readings import syllable_parts
from imagetalk.text.sandhi import apply_sandhi
from imagetalk.text.words import cut as cut_words
from imagetalk.types import Item, Pause, Syllable

__all__ = [
    "to_items",
    "skipped_characters",
    "display_text",
    "format_reading",
    "PAUSE_COMMA_S",
    "PAUSE_STOP_S",
    "PAUSE_QUESTION_S",
    "PAUSE_ELLIPSIS_S",
    "PAUSE_LINE_S",
]

_log = logging.getLogger(__name__)

PAUSE_COMMA_S = 0.25
PAUSE_STOP_S = 0.45
PAUSE_QUESTION_S = 0.5
PAUSE_ELLIPSIS_S = 0.6
PAUSE_LINE_S = 0.5

# Keys are characters *after* NFKC (full-width ，；：？！ fold to ASCII; 。、 stay).
_PAUSE_CHARS = {
    ",": PAUSE_COMMA_S, "、": PAUSE_COMMA_S, ";": PAUSE_COMMA_S, ":": PAUSE_COMMA_S,
    "—": PAUSE_COMMA_S, "―": PAUSE_COMMA_S,  # em dash (Chinese ——)
    "。": PAUSE_STOP_S, "｡": PAUSE_STOP_S, ".": PAUSE_STOP_S,
    "?": PAUSE_QUESTION_S, "!": PAUSE_QUESTION_S, "‼": PAUSE_QUESTION_S, "⁇": PAUSE_QUESTION_S,
    "⋯": PAUSE_ELLIPSIS_S,  # Taiwan input methods type ⋯⋯ for ……
    "\n": PAUSE_LINE_S,
}  # fmt: skip
# Folded before NFKC, which would make them something else: Big-5 text uses ︰ as a colon.
_PRE_FOLD = {"︰": ":"}
_LINE_BREAKS = "\r\n\v\f\x1c\x1d\x1e\x85\u2028\u2029"

_HAN_RE = re.compile(
    "[\u3007\u3400-\u4dbf\u4e00-\u9fff\uf900-\ufaff\U00020000-\U0002fa1f\U00030000-\U0003134f]"
)

# 兒化: the 儿 after these characters is an r-suffix, one syllable with the one before
# (哪兒 nar3, 玩兒 wanr2); elsewhere 儿 is its own syllable (女兒 nv3 er2, 兒子 er2 zi5).
_ERHUA_BEFORE = set("哪这那玩点会块事孩天活空画歌面门份劲头明今昨边味字词曲号样伴影眼心儿鸟花猫狗")
_NOT_ERHUA = {"女儿", "婴儿", "孤儿", "幼儿", "健儿", "男儿", "胎儿", "宠儿", "患儿", "孩儿", "犬儿", "混血儿"}


@dataclass(slots=True)
class _Token:
    char: str  # after NFKC / number reading: what is looked up
    shown: str  # the original text it stands for ("" for the 2nd+ piece of one original char)
    source: int  # index into the original text, -1 for characters read out of a number
    kind: str = ""  # number kind: "", "d" digits, "o" ordinal, "n" counted


@dataclass(slots=True)
class _Rec:
    """One syllable being built."""

    text: str
    char: str  # Simplified character or Latin letter (for the sandhi rules)
    cite: str
    word: int
    word_text: str
    kind: str
    source: int


@functools.lru_cache(maxsize=4096)
def _fold_char(ch: str) -> str:
    return _PRE_FOLD.get(ch) or unicodedata.normalize("NFKC", ch) or ch


def _fold(text: str, offset: int = 0) -> list[_Token]:
    """NFKC per character, line breaks made ``\\n``, keeping each character's origin
    (``offset`` is added to the indices)."""
    tokens: list[_Token] = []
    append = tokens.append
    i = 0
    n = len(text)
    while i < n:
        ch = text[i]
        if ch in _LINE_BREAKS:
            append(_Token("\n", "\n", i + offset))
            i += 2 if text.startswith("\r\n", i) else 1
            continue
        folded = _fold_char(ch)
        if len(folded) == 1:
            append(_Token(folded, ch, i + offset))
        else:
            for k, piece in enumerate(folded):
                append(_Token(piece, ch if k == 0 else "", i + offset))
        i += 1
    return tokens


def _spell_numbers(tokens: list[_Token]) -> list[_Token]:
    """Replace Arabic numbers (dates, times, money ...) with their Chinese readings."""
    flat = "".join(t.char for t in tokens)
    if len(flat) != len(tokens) or not any(c.isdigit() for c in flat):
        return tokens
    out: list[_Token] = []
    pos = 0
    for start, end, reading in spell_numbers(flat):
        out.extend(tokens[pos:start])
        shown = "".join(t.shown for t in tokens[start:end])
        for c, kind in reading:
            out.append(_Token(c, c, -1, kind))
        if not reading and shown.strip():
            _log.debug("number %r read as nothing", shown)
        pos = end
    out.extend(tokens[pos:])
    return out


def _pause_value(tokens: list[_Token], i: int) -> tuple[float, int] | None:
    """(seconds, tokens used) if a pause starts at ``tokens[i]``, else None."""
    c = tokens[i].char
    if c in ".。…⋯":
        j = i
        while j < len(tokens) and tokens[j].char == c:
            j += 1
        if j - i >= 2 or c in "…⋯":
            return PAUSE_ELLIPSIS_S, j - i
    if c in _PAUSE_CHARS:
        return _PAUSE_CHARS[c], 1
    return None


@functools.lru_cache(maxsize=1)
def _opencc(config: str):
    import opencc

    return opencc.OpenCC(config)


@functools.lru_cache(maxsize=4096)
def _simplified(run: str) -> str:
    """A Han run in Simplified characters (cached: runs repeat, and the polyphone
    prefetch asks for the same runs as the run plan)."""
    return _convert_1to1(run, "tw2s")


def _convert_1to1(run: str, config: str) -> str:
    """``run`` converted with OpenCC ``config``, one character for one character."""
    cc = _opencc(config)
    out = cc.convert(run)
    if len(out) == len(run):
        return out
    return "".join(c if len(c := cc.convert(ch)) == 1 else ch for ch in run)


# One syllable of a Han run: (token indices it covers, citation reading, word number
# in the run, word start, word end).
_PlanSyl = tuple[tuple[int, ...], str, int, int, int]


@functools.lru_cache(maxsize=4096)
def _run_plan(original: str, use_g2pm: bool) -> tuple[str, tuple[_PlanSyl, ...], tuple[int, ...]]:
    """Everything about a Han run that depends only on its characters, cached (runs repeat).

    Returns the Simplified run, its syllables and the indices of characters without a reading.
    """
    simplified = _simplified(original)
    readings = read_run(simplified, original, use_g2pm)
    plan: list[list] = []
    unknown: list[int] = []
    pos = 0
    for w, word in enumerate(cut_words(simplified)):
        end = pos + len(word)
        for i in range(pos, end):
            reading = readings[i]
            char = simplified[i]
            if not reading:
                unknown.append(i)
                continue
            # pypinyin bakes 一/不 sandhi into some phrases (一百 yi4): back to citation tones.
            if char == "一" and reading in ("yi2", "yi4"):
                reading = "yi1"
            elif char == "不" and reading == "bu2":
                reading = "bu4"
            if (
                char == "儿"
                and plan
                and plan[-1][2] == w
                and not plan[-1][1][:-1].endswith("r")
                and (reading == "er5" or simplified[i - 1] in _ERHUA_BEFORE)
                and word not in _NOT_ERHUA
                and i > 0
                and simplified[i - 1] != "儿"
            ):
                prev = plan[-1]
                base = prev[1][:-1]
                base = base[:-1] if base.endswith("r") else base
                prev[1] = base + "r" + prev[1][-1]
                prev[0] = (*prev[0], i)
                continue
            plan.append([(i,), reading, w, pos, end])
        pos = end
    return simplified, tuple(tuple(p) for p in plan), tuple(unknown)


def _han_records(run: list[_Token], word_base: int, use_g2pm: bool, unknown: list[str]) -> list[_Rec]:
    simplified, plan, missing = _run_plan("".join(t.char for t in run), use_g2pm)
    texts = [t.shown or t.char for t in run]
    unknown.extend(texts[i] for i in missing)
    recs: list[_Rec] = []
    word_text = ""
    last_word = -1
    for idx, cite, w, start, end in plan:
        if w != last_word:
            word_text = "".join(texts[start:end])
            last_word = w
        first = idx[0]
        tok = run[first]
        text = texts[first] if len(idx) == 1 else "".join(texts[k] for k in idx)
        recs.append(_Rec(text, simplified[first], cite, word_base + w, word_text, tok.kind, tok.source))
    return recs


def _latin_records(run: list[_Token], word: int, spelled: list[str]) -> list[_Rec]:
    """An English word or acronym as loanword syllables or letters (:mod:`imagetalk.text.english`)."""
    word_text = "".join(t.shown for t in run)
    pieces, unknown = read_word("".join(t.char for t in run))
    if unknown:
        spelled.append(word_text)
    recs = []
    for start, end, readings in pieces:
        shown = "".join(t.shown for t in run[start:end])
        for k, reading in enumerate(readings):
            recs.append(_Rec(shown if k == 0 else "", run[start].char, reading, word, word_text, "", run[start].source))
    return recs


def _is_latin(c: str) -> bool:
    return c.isascii() and c.isalpha()


def _latin_end(tokens: list[_Token], i: int) -> int:
    """End of the Latin word at ``tokens[i]``: letters, joined by - or ' before a letter (Wi-Fi)."""
    j = i + 1
    while j < len(tokens) and (_is_latin(tokens[j].char) or (tokens[j].char in WORD_JOINERS and j + 1 < len(tokens)
                                                           and _is_latin(tokens[j + 1].char))):
        j += 1
    return j


#: Texts are read in chunks of about this many characters, cut only after a sentence end
#: (。！？!? or a line break) that a Han character follows: no number, pause run or clause
#: spans such a cut, so the result is the same as in one piece while the intermediate
#: structures (tokens, records) stay the size of one chunk.
CHUNK_CHARS = 2000
_CUT_RE = re.compile("(?<=[。！？!?\n\uff0e\uff61])(?=" + _HAN_RE.pattern + ")")


def _chunks(text: str):
    """(offset, piece) of ``text`` cut at sentence ends, pieces of about CHUNK_CHARS."""
    start = 0
    n = len(text)
    while n - start > CHUNK_CHARS:
        m = _CUT_RE.search(text, start + CHUNK_CHARS)
        if m is None:
            break
        yield start, text[start : m.start()]
        start = m.start()
    yield start, text[start:]


def _han_runs(tokens: list[_Token]) -> Iterator[str]:
    """The runs of Han characters in ``tokens``, as :func:`_clauses` will cut them."""
    run: list[str] = []
    for tok in tokens:
        if _HAN_RE.match(tok.char):
            run.append(tok.char)
        elif run:
            yield "".join(run)
            run = []
    if run:
        yield "".join(run)


def _clauses(tokens: list[_Token], state: dict, use_g2pm: bool, skipped: list[str], unknown: list[str]):
    """Pass 1 over one chunk: clauses of syllable records, separated by pauses."""
    parts: list[list[_Rec] | Pause] = [[]]
    word, spelled = state["word"], state["spelled"]
    n = len(tokens)
    if use_g2pm:
        prefetch((_simplified(run), run) for run in _han_runs(tokens))  # one model batch per chunk
    i = 0
    while i < n:
        tok = tokens[i]
        clause = parts[-1]
        if _HAN_RE.match(tok.char):
            j = i + 1
            while j < n and _HAN_RE.match(tokens[j].char):
                j += 1
            assert isinstance(clause, list)
            recs = _han_records(tokens[i:j], word, use_g2pm, unknown)
            clause.extend(recs)
            word = (recs[-1].word if recs else word) + 1
            i = j
            continue
        if _is_latin(tok.char):
            j = _latin_end(tokens, i)
            assert isinstance(clause, list)
            clause.extend(_latin_records(tokens[i:j], word, spelled))
            word += 1
            i = j
            continue
        pause = _pause_value(tokens, i)
        if pause is not None:
            seconds, used = pause
            shown = "".join(t.shown for t in tokens[i : i + used]) or tok.char
            parts.append(Pause(shown, seconds))
            parts.append([])
            i += used
            continue
        c = tok.char
        if tok.shown and not c.isspace() and not unicodedata.category(c).startswith(("P", "Z", "C")):
            skipped.append(tok.shown)
        i += 1
    state["word"] = word
    return parts


def _analyze(
    text: str | bytes, encoding: str | None = None, use_g2pm: bool = True
) -> tuple[list[tuple[Item, int]], list[str]]:
    """Items with the index of the original character each came from (-1: from a number
    or a pause), and the characters that were skipped."""
    skipped: list[str] = []
    items = list(_generate(text, encoding, use_g2pm, skipped))
    return items, skipped


def _generate(
    text: str | bytes, encoding: str | None, use_g2pm: bool, skipped: list[str]
) -> Iterator[tuple[Item, int]]:
    """Yield (item, source index) chunk by chunk; ``skipped`` is filled on the way."""
    if isinstance(text, bytes | bytearray | memoryview):
        text = decode_text(bytes(text), encoding)
    if not isinstance(text, str):
        raise TextInputError(f"the text must be str or bytes, not {type(text).__name__}")
    if not text.strip():
        raise TextInputError("the text is empty; type some Chinese characters to speak")
    normalized = unicodedata.normalize("NFC", text)

    unknown: list[str] = []
    any_items = False
    pending: list[Pause] = []
    state: dict = {"word": 0, "spelled": []}
    for offset, piece in _chunks(normalized):
        parts = _clauses(_spell_numbers(_fold(piece, offset)), state, use_g2pm, skipped, unknown)
        # Pass 2: sandhi per clause; neighbouring pauses merge (longest wins).
        for part in parts:
            if isinstance(part, Pause):
                pending.append(part)
                continue
            if not part:
                continue
            if pending and any_items:
                yield Pause("".join(p.text for p in pending), max(p.seconds for p in pending)), -1
            pending.clear()
            spoken = apply_sandhi([r.char for r in part], [r.cite for r in part], [r.word for r in part],
                                  [r.kind for r in part])  # fmt: skip
            for rec, said in zip(part, spoken, strict=True):
                initial, final, zhuyin = syllable_parts(rec.cite)
                syl = Syllable(rec.text, rec.cite, said, initial, final, zhuyin, rec.word_text)
                yield syl, rec.source
            any_items = True
        del parts
    if state["spelled"]:
        words = ", ".join(repr(w) for w in dict.fromkeys(state["spelled"]))
        _log.warning("spelled %s letter by letter; add a reading to text/data/loanwords.tsv", words)
    if unknown:
        _log.warning("no reading known for %s; skipped", " ".join(dict.fromkeys(unknown)))
        skipped.extend(unknown)

    if not any_items:
        shown = text.strip()
        shown = shown if len(shown) <= 30 else shown[:27] + "..."
        raise TextInputError(f"nothing speakable in {shown!r}; type Chinese characters or English words")


def to_items(text: str | bytes, *, encoding: str | None = None, g2pm: bool = True) -> tuple[Item, ...]:
    """Syllables and pauses of a Chinese text, in speaking order.

    Every Han character gives one :class:`Syllable` (an r-suffix 兒 joins the one
    before it: 玩兒 is one syllable ``wanr2``). Traditional text stays Traditional in
    ``text``; readings are looked up on Simplified and restricted to the original
    character's. ``pinyin`` is the dictionary reading, ``spoken`` the reading after
    tone sandhi, which voice and lips follow. Numbers, dates, times, money, phone
    numbers and units are read in Chinese; English words as loanwords (``iPhone`` ->
    ai4 feng1), acronyms and unknown words letter by letter (``AI`` -> ei1 ai4).
    Punctuation gives a :class:`Pause`: ，、,;；：: 0.25 s, 。. 0.45 s, ？！?! 0.5 s,
    …… / ... 0.6 s, a line break 0.5 s; neighbouring pauses merge (longest wins, texts
    joined), leading and trailing pauses are dropped. Quotes, brackets, emoji skipped.

    Parameters
    ----------
    text : str or bytes
        The text; bytes are decoded by :func:`imagetalk.text.decode_text`.
    encoding : str, optional
        Force this encoding for bytes.
    g2pm : bool
        Ask the g2pM polyphone model about polyphones outside dictionary phrases
        (the default; ``False`` leaves them to pypinyin's single-character default).

    Returns
    -------
    tuple of Item

    Raises
    ------
    TextInputError
        The text is empty, undecodable, or has nothing to speak.
    """
    return tuple(item for item, _ in _generate(text, encoding, g2pm, []))


def skipped_characters(text: str | bytes, *, encoding: str | None = None) -> tuple[str, ...]:
    """The characters :func:`to_items` skips (emoji, symbols, unknown Han ...)."""
    _, skipped = _analyze(text, encoding)
    return tuple(skipped)


def display_text(text: str, script: str | None) -> str:
    """``text`` in the script to display; speech does not change.

    Parameters
    ----------
    text : str
        An item's text or any text.
    script : {"traditional", "simplified", None, "original"}
        ``"traditional"`` converts with OpenCC ``s2twp`` (Taiwan forms and words),
        ``"simplified"`` with ``tw2s``; ``None``/``"original"`` keeps the text. The
        result always has as many characters as ``text`` (phrase conversions that
        would change the length fall back to character by character).

    Raises
    ------
    ValueError
        ``script`` is not one of these.
    """
    if script in (None, "original"):
        return text
    if script == "traditional":
        out = _opencc("s2twp").convert(text)
        return out if len(out) == len(text) else _convert_1to1(text, "s2tw")
    if script == "simplified":
        return _convert_1to1(text, "tw2s")
    raise ValueError(f"unknown script {script!r}; use traditional or simplified")


def format_reading(items: tuple[Item, ...] | list[Item]) -> str:
    """One readable line: the text, its Zhuyin and its spoken pinyin.

    ``"你好，世界 | ㄋㄧˇ ㄏㄠˇ ， ㄕˋ ㄐㄧㄝˋ | ni2 hao3 , shi4 jie4"``. Zhuyin shows
    dictionary tones (as Taiwan textbooks do), the pinyin part the spoken ones;
    a pause is shown as its punctuation (a line break as ``/``).
    """
    text, zhuyin, spoken = [], [], []
    for it in items:
        if isinstance(it, Syllable):
            text.append(it.text)
            zhuyin.append(it.zhuyin)
            spoken.append(it.spoken)
        else:
            mark = "/" if "\n" in it.text else it.text.strip() or ","
            text.append(mark.replace("/", " / "))
            zhuyin.append(mark)
            spoken.append(mark)
    return f"{''.join(text)} | {' '.join(zhuyin)} | {' '.join(spoken)}"
