"""Chinese text to syllables and pauses.

Steps: fold full-width and compatibility forms (NFKC, per character so that the
original characters are kept for display), read Arabic numbers as Chinese
characters, convert every run of Han characters to Simplified with OpenCC
``tw2s`` (one character for one character, so the original text is kept), look
the run up with pypinyin (its phrase dictionary has Simplified keys only), and
turn punctuation into pauses.
"""

from __future__ import annotations

import functools
import re
import unicodedata
from collections.abc import Iterator
from dataclasses import dataclass

from pypinyin import Style, lazy_pinyin
from pypinyin.contrib.tone_convert import to_finals, to_initials
from pypinyin.seg.simpleseg import seg as _pypinyin_seg

from imagetalk.errors import TextInputError
from imagetalk.types import Item, Pause, Syllable

__all__ = [
    "to_items",
    "to_zhuyin",
    "read_number",
    "PAUSE_COMMA_S",
    "PAUSE_STOP_S",
    "PAUSE_QUESTION_S",
    "PAUSE_ELLIPSIS_S",
    "PAUSE_LINE_S",
]

PAUSE_COMMA_S = 0.25
PAUSE_STOP_S = 0.45
PAUSE_QUESTION_S = 0.5
PAUSE_ELLIPSIS_S = 0.6
PAUSE_LINE_S = 0.5

# Keys are characters *after* NFKC (full-width ，；：？！ fold to ASCII; 。、 stay).
_PAUSE_CHARS = {
    ",": PAUSE_COMMA_S,
    "、": PAUSE_COMMA_S,
    ";": PAUSE_COMMA_S,
    ":": PAUSE_COMMA_S,
    "—": PAUSE_COMMA_S,  # em dash (Chinese ——)
    "―": PAUSE_COMMA_S,
    "。": PAUSE_STOP_S,
    "｡": PAUSE_STOP_S,
    ".": PAUSE_STOP_S,
    "?": PAUSE_QUESTION_S,
    "!": PAUSE_QUESTION_S,
    "‼": PAUSE_QUESTION_S,
    "⋯": PAUSE_ELLIPSIS_S,  # Taiwan input methods type ⋯⋯ for ……
    "\n": PAUSE_LINE_S,
}
# Folded before NFKC, which would make them something else: Big-5 text uses ︰ as a colon.
_PRE_FOLD = {"︰": ":"}
_LINE_BREAKS = "\r\n\v\f\x1c\x1d\x1e\x85\u2028\u2029"

_HAN_RE = re.compile(
    "[\u3007\u3400-\u4dbf\u4e00-\u9fff\uf900-\ufaff\U00020000-\U0002fa1f\U00030000-\U0003134f]"
)
_READING_RE = re.compile(r"^([a-zê]+)([1-5])$")

# ----------------------------------------------------------------------------- numbers

_DIGITS = "零一二三四五六七八九"
_GROUP_UNITS = ("", "萬", "億", "兆")
_NUMBER_RE = re.compile(r"[0-9]{1,3}(?:,[0-9]{3})+(?:\.[0-9]+)?%?|[0-9]+(?:\.[0-9]+)?%?")


def _read_digits(digits: str) -> str:
    """Digit by digit: ``"2024"`` -> ``"二零二四"``."""
    return "".join(_DIGITS[int(d)] for d in digits)


def _read_group(n: int) -> str:
    """0 < n < 10000 in 千百十 units, inner zeros read once: 1010 -> 一千零一十."""
    out = ""
    zero = False
    for digit, unit in ((n // 1000, "千"), (n // 100 % 10, "百"), (n // 10 % 10, "十"), (n % 10, "")):
        if digit == 0:
            zero = bool(out)
            continue
        if zero:
            out += "零"
            zero = False
        out += _DIGITS[digit] + unit
    return out


def _read_cardinal(n: int) -> str:
    """A non-negative integer below 10**16 the way it is counted: 100010 -> 十萬零一十."""
    if n == 0:
        return "零"
    groups = []
    while n:
        groups.append(n % 10000)
        n //= 10000
    out = ""
    zero = False
    for i in reversed(range(len(groups))):
        g = groups[i]
        if g == 0:
            zero = bool(out)
            continue
        if out and (zero or g < 1000):
            out += "零"
        out += _read_group(g) + _GROUP_UNITS[i]
        zero = False
    return out[1:] if out.startswith("一十") else out


def read_number(number: str, next_char: str = "") -> str:
    """Chinese reading of an Arabic number (``[0-9,.%]``) as it appears in text.

    Integers and decimals are counted (``123`` -> 一百二十三, ``3.14`` -> 三點一四,
    ``1,000`` -> 一千, ``50%`` -> 百分之五十). Digit strings that look like codes are
    read digit by digit: a leading zero (``0912``), a four-digit year before 年
    (``2024年`` -> 二零二四年), or seven or more digits not ending in 00 (phone
    numbers), or anything too long to count.

    Parameters
    ----------
    number : str
        The digits as matched in the text.
    next_char : str
        The character after the number (``"年"`` makes a year).
    """
    percent = number.endswith("%")
    number = number.rstrip("%")
    grouped = "," in number
    number = number.replace(",", "")
    whole, _, fraction = number.partition(".")
    if not grouped and (
        (len(whole) > 1 and whole.startswith("0"))
        or (len(whole) == 4 and not fraction and not percent and next_char == "年")
        or (len(whole) >= 7 and not whole.endswith("00"))
        or len(whole) > 16
    ):
        out = _read_digits(whole)
    else:
        out = _read_cardinal(int(whole))
    if fraction:
        out += "點" + _read_digits(fraction)
    return "百分之" + out if percent else out


# ----------------------------------------------------------------------------- zhuyin

_ZHUYIN_INITIALS = {
    "b": "ㄅ", "p": "ㄆ", "m": "ㄇ", "f": "ㄈ", "d": "ㄉ", "t": "ㄊ", "n": "ㄋ", "l": "ㄌ",
    "g": "ㄍ", "k": "ㄎ", "h": "ㄏ", "j": "ㄐ", "q": "ㄑ", "x": "ㄒ",
    "zh": "ㄓ", "ch": "ㄔ", "sh": "ㄕ", "r": "ㄖ", "z": "ㄗ", "c": "ㄘ", "s": "ㄙ",
}  # fmt: skip
_ZHUYIN_FINALS = {
    "a": "ㄚ", "o": "ㄛ", "e": "ㄜ", "ê": "ㄝ", "ai": "ㄞ", "ei": "ㄟ", "ao": "ㄠ", "ou": "ㄡ",
    "an": "ㄢ", "en": "ㄣ", "ang": "ㄤ", "eng": "ㄥ", "ong": "ㄨㄥ", "er": "ㄦ",
    "i": "ㄧ", "ia": "ㄧㄚ", "io": "ㄧㄛ", "ie": "ㄧㄝ", "iai": "ㄧㄞ", "iao": "ㄧㄠ", "iou": "ㄧㄡ",
    "ian": "ㄧㄢ", "in": "ㄧㄣ", "iang": "ㄧㄤ", "ing": "ㄧㄥ", "iong": "ㄩㄥ",
    "u": "ㄨ", "ua": "ㄨㄚ", "uo": "ㄨㄛ", "uai": "ㄨㄞ", "uei": "ㄨㄟ", "uan": "ㄨㄢ",
    "uen": "ㄨㄣ", "uang": "ㄨㄤ", "ueng": "ㄨㄥ",
    "v": "ㄩ", "ve": "ㄩㄝ", "van": "ㄩㄢ", "vn": "ㄩㄣ",
}  # fmt: skip
# Whole syllables the initial + final split does not cover.
_ZHUYIN_SPECIAL = {
    "yo": "ㄧㄛ",
    "wong": "ㄨㄥ",
    "m": "ㄇ",
    "n": "ㄣ",
    "ng": "ㄫ",
    "hm": "ㄏㄇ",
    "hng": "ㄏㄫ",
}
_ZHUYIN_TONES = {"1": "", "2": "ˊ", "3": "ˇ", "4": "ˋ"}
_ZHUYIN_INPUT_RE = re.compile(r"^([a-zê]+)([1-5]?)$")
_APICAL = frozenset({"zh", "ch", "sh", "r", "z", "c", "s"})


def _split(base: str) -> tuple[str, str]:
    """Strict initial and final of a toneless syllable (``"ju"`` -> ``("j", "v")``)."""
    return to_initials(base, strict=True), to_finals(base, strict=True)


@functools.lru_cache(maxsize=4096)
def to_zhuyin(pinyin_tone3: str) -> str:
    """Taiwan-style Zhuyin of one syllable: ``"ma3"`` -> ``"ㄇㄚˇ"``, ``"de5"`` -> ``"˙ㄉㄜ"``.

    Tone 1 has no mark, 2-4 are ˊˇˋ after the symbols, the neutral tone (5) is ˙
    *before* them. ``ü`` may be written ``v``, ``u:`` or ``ü``; ``zhi``/``zi`` and
    the like have no vowel symbol (ㄓ, ㄗ). A missing tone digit counts as tone 1.

    Raises
    ------
    ValueError
        ``pinyin_tone3`` is not a Mandarin syllable.
    """
    m = _ZHUYIN_INPUT_RE.match(pinyin_tone3.strip().lower().replace("u:", "v").replace("ü", "v"))
    if not m:
        raise ValueError(f"not a Mandarin syllable: {pinyin_tone3!r}")
    base, tone = m.group(1), m.group(2) or "1"
    if base in _ZHUYIN_SPECIAL:
        body = _ZHUYIN_SPECIAL[base]
    else:
        initial, final = _split(base)
        if final == "i" and initial in _APICAL:
            body = _ZHUYIN_INITIALS[initial]
        elif (
            (initial and initial not in _ZHUYIN_INITIALS)
            or final not in _ZHUYIN_FINALS
            or (final.startswith("v") and initial not in ("", "j", "q", "x", "n", "l"))
        ):
            raise ValueError(f"not a Mandarin syllable: {pinyin_tone3!r}")
        else:
            body = _ZHUYIN_INITIALS.get(initial, "") + _ZHUYIN_FINALS[final]
        if _respell(initial, final) != base:
            raise ValueError(f"not a Mandarin syllable: {pinyin_tone3!r}")
    return "˙" + body if tone == "5" else body + _ZHUYIN_TONES[tone]


# Strict finals back to written pinyin, to check that a split really was a syllable.
_UNSPELL = {"iou": "iu", "uei": "ui", "uen": "un"}


def _respell(initial: str, final: str) -> str:
    """Written pinyin of a strict initial + final (zero-initial y/w rules, ju -> j+v)."""
    if initial:
        if initial in "jqx" and final.startswith("v"):
            return initial + "u" + final[1:]
        return initial + _UNSPELL.get(final, final)
    if final.startswith("i"):
        return "y" + (final if final in ("i", "in", "ing") else final[1:])
    if final.startswith("u"):
        return "w" + ("u" if final == "u" else final[1:])
    if final.startswith("v"):
        return "yu" + final[1:]
    return final


# ----------------------------------------------------------------------------- readings

# Readings pypinyin gives that a voice and the lips cannot use as they are.
_NASAL_RESPELL = {"n": "en", "ng": "en", "m": "mu", "hm": "hen", "hng": "heng", "ê": "ei", "r": "er"}
# 一 and 不 take their citation tones: pypinyin bakes tone sandhi into only some of
# its phrases (一百 yi4, 一天 yi4, 一个 yi2 ...), so the sandhi step starts from these.
_CHAR_OVERRIDES = {"嗯": "en1", "一": "yi1", "不": "bu4"}


def _fix_reading(char: str, reading: str) -> str | None:
    """Normalize a pypinyin TONE3 reading; None if ``char`` has no reading."""
    if char in _CHAR_OVERRIDES:
        return _CHAR_OVERRIDES[char]
    m = _READING_RE.match(reading)
    if not m:
        return None
    base, tone = m.groups()
    base = _NASAL_RESPELL.get(base, base)
    return base + tone


@functools.lru_cache(maxsize=1)
def _opencc():
    import opencc

    return opencc.OpenCC("tw2s")


def _to_simplified(run: str) -> str:
    """``run`` in Simplified, one character for one character."""
    cc = _opencc()
    out = cc.convert(run)
    if len(out) == len(run):
        return out
    chars = []
    for ch in run:
        conv = cc.convert(ch)
        chars.append(conv if len(conv) == 1 else ch)
    return "".join(chars)


def _words(simplified: str) -> Iterator[tuple[int, int]]:
    """(start, end) of the words pypinyin's phrase matcher finds in a Han run."""
    pos = 0
    for word in _pypinyin_seg(simplified):
        end = pos + len(word)
        yield pos, end
        pos = end
    if pos != len(simplified):  # pypinyin split differently: one word per character
        yield from ((i, i + 1) for i in range(pos, len(simplified)))


def _read_run(simplified: str) -> list[tuple[str, int, int]]:
    """Per character: (raw TONE3 reading or "", word start, word end)."""
    out: list[tuple[str, int, int]] = []
    for start, end in _words(simplified):
        word = simplified[start:end]
        readings = lazy_pinyin(word, style=Style.TONE3, neutral_tone_with_five=True, strict=True)
        if len(readings) != len(word):
            readings = [
                (lazy_pinyin(c, style=Style.TONE3, neutral_tone_with_five=True, strict=True) or [""])[0]
                for c in word
            ]
        out.extend((r, start, end) for r in readings)
    return out


@functools.lru_cache(maxsize=4096)
def _syllable_parts(reading: str) -> tuple[str, str, str]:
    """(initial, final, zhuyin) of a normalized TONE3 reading."""
    base = reading[:-1]
    initial, final = _split(base)
    return initial, final, to_zhuyin(reading)


# ----------------------------------------------------------------------------- tokens


@dataclass
class _Token:
    char: str  # after NFKC / number reading: what is looked up
    shown: str  # the original text it stands for ("" for the 2nd+ piece of one original char)
    source: int  # index into the original text, -1 for characters read out of a number


def _fold(text: str) -> list[_Token]:
    """NFKC per character, line breaks made ``\\n``, keeping each character's origin."""
    tokens: list[_Token] = []
    i = 0
    while i < len(text):
        ch = text[i]
        if ch in _LINE_BREAKS:
            tokens.append(_Token("\n", "\n", i))
            i += 2 if text.startswith("\r\n", i) else 1
            continue
        folded = _PRE_FOLD.get(ch) or unicodedata.normalize("NFKC", ch) or ch
        for k, piece in enumerate(folded):
            tokens.append(_Token(piece, ch if k == 0 else "", i))
        i += 1
    return tokens


def _spell_numbers(tokens: list[_Token]) -> list[_Token]:
    """Replace Arabic numbers with their Chinese readings."""
    flat = "".join(t.char for t in tokens)
    if not any(c.isdigit() for c in flat):
        return tokens
    out: list[_Token] = []
    pos = 0
    for m in _NUMBER_RE.finditer(flat):
        out.extend(tokens[pos : m.start()])
        next_char = flat[m.end() : m.end() + 1]
        out.extend(_Token(c, c, -1) for c in read_number(m.group(), next_char))
        pos = m.end()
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


def _shown(tokens: list[_Token]) -> str:
    return "".join(t.shown for t in tokens)


def _analyze(text: str) -> tuple[list[tuple[Item, int]], list[str]]:
    """Items with the index of the original character each came from (-1: from a number
    or a pause), and the unspeakable characters that were skipped."""
    if not isinstance(text, str):
        raise TextInputError(f"the text must be a str, not {type(text).__name__}; decode bytes first")
    if not text.strip():
        raise TextInputError("the text is empty; type some Chinese characters to speak")
    tokens = _spell_numbers(_fold(unicodedata.normalize("NFC", text)))

    items: list[tuple[Item, int]] = []
    skipped: list[str] = []
    pending: list[Pause] = []

    def flush_pause() -> None:
        if pending and any(isinstance(it, Syllable) for it, _ in items):
            seconds = max(p.seconds for p in pending)
            items.append((Pause("".join(p.text for p in pending), seconds), -1))
        pending.clear()

    i = 0
    n = len(tokens)
    while i < n:
        tok = tokens[i]
        if _HAN_RE.match(tok.char):
            j = i
            while j < n and _HAN_RE.match(tokens[j].char):
                j += 1
            run = tokens[i:j]
            simplified = _to_simplified("".join(t.char for t in run))
            for k, (raw, ws, we) in enumerate(_read_run(simplified)):
                reading = _fix_reading(simplified[k], raw)
                if reading is None:
                    skipped.append(run[k].shown or run[k].char)
                    continue
                flush_pause()
                initial, final, zhuyin = _syllable_parts(reading)
                syl = Syllable(
                    text=run[k].shown or run[k].char,
                    pinyin=reading,
                    spoken=reading,
                    initial=initial,
                    final=final,
                    zhuyin=zhuyin,
                    word=_shown(run[ws:we]) if we - ws > 1 else run[k].shown or run[k].char,
                )
                items.append((syl, run[k].source))
            i = j
            continue
        pause = _pause_value(tokens, i)
        if pause is not None:
            seconds, used = pause
            shown = _shown(tokens[i : i + used]) or tokens[i].char
            pending.append(Pause(shown, seconds))
            i += used
            continue
        c = tok.char
        if tok.shown and not c.isspace() and not unicodedata.category(c).startswith("P"):
            skipped.append(tok.shown)
        i += 1

    if not any(isinstance(it, Syllable) for it, _ in items):
        shown = text.strip()
        shown = shown if len(shown) <= 30 else shown[:27] + "..."
        raise TextInputError(f"nothing speakable in {shown!r}; type Chinese characters")
    return items, skipped


def to_items(text: str) -> tuple[Item, ...]:
    """Syllables and pauses of a Chinese text, in speaking order.

    Every Han character gives one :class:`Syllable` (Traditional text stays
    Traditional in ``text``; readings come from pypinyin's Simplified phrase
    dictionary). Arabic numbers are read in Chinese first. Punctuation gives a
    :class:`Pause`: ，、,;；：: 0.25 s, 。. 0.45 s, ？！?! 0.5 s, …… / ... 0.6 s, a line
    break 0.5 s; neighbouring pauses merge into one (longest wins, texts joined),
    leading and trailing pauses are dropped. Quotes and brackets are ignored;
    Latin letters, emoji and other unspeakable characters are skipped.

    Raises
    ------
    TextInputError
        The text is empty, or has no Chinese character to speak.
    """
    items, _ = _analyze(text)
    while items and isinstance(items[-1][0], Pause):
        items.pop()
    return tuple(item for item, _ in items)


def skipped_characters(text: str) -> tuple[str, ...]:
    """The characters :func:`to_items` skips as unspeakable (Latin letters, emoji ...)."""
    _, skipped = _analyze(text)
    return tuple(skipped)
