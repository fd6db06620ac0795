"""Single syllables: initial/final split, Taiwan-style Zhuyin, r-suffixed finals, letters.

A syllable is written in TONE3 pinyin with ``v`` for ``ü``: ``"lv4"``, ``"de5"``.
Besides the ordinary syllables this module knows the syllabic nasals of
interjections (``n``, ``ng``, ``m``, ``hm``, ``hng``), ``ê`` and the r-suffixed
(兒化) syllables: ``"wanr2"`` is one syllable whose ``final`` is ``"uanr"`` (the
strict final plus ``r``) and whose Zhuyin is ``ㄨㄢˊㄦ``.
"""

from __future__ import annotations

import functools
import re

from pypinyin.contrib.tone_convert import to_finals, to_initials

__all__ = ["to_zhuyin", "syllable_parts", "is_syllable", "LETTER_READINGS", "base_syllables"]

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
# Whole syllables the initial + final split does not cover: (initial, final, zhuyin body).
# The syllabic nasals keep the nasal as their final, so the mouth closes for m and
# stays half open for n/ng.
_SPECIAL = {
    "yo": ("", "io", "ㄧㄛ"),
    "wong": ("", "ueng", "ㄨㄥ"),
    "m": ("", "m", "ㄇ"),
    "n": ("", "n", "ㄋ"),
    "ng": ("", "ng", "ㄫ"),
    "hm": ("h", "m", "ㄏㄇ"),
    "hng": ("h", "ng", "ㄏㄫ"),
    "ê": ("", "ê", "ㄝ"),
    "e": ("", "e", "ㄜ"),
    "er": ("", "er", "ㄦ"),
}
_ZHUYIN_TONES = {"1": "", "2": "ˊ", "3": "ˇ", "4": "ˋ", "5": ""}
_INPUT_RE = re.compile(r"^([a-zê]+?)(r?)([1-5]?)$")
_APICAL = frozenset({"zh", "ch", "sh", "r", "z", "c", "s"})
_UNSPELL = {"iou": "iu", "uei": "ui", "uen": "un"}

#: Latin letters as Mandarin syllables a Chinese voice can say, the way Taiwan and
#: Mainland speakers spell acronyms. Letters that need two or three syllables
#: (F = ai2 fu5) give several Syllables; only the first carries the letter as text.
LETTER_READINGS: dict[str, tuple[str, ...]] = {
    "A": ("ei1",), "B": ("bi4",), "C": ("xi1",), "D": ("di4",), "E": ("yi4",),
    "F": ("ai2", "fu5"), "G": ("ji4",), "H": ("ei1", "qi1"), "I": ("ai4",), "J": ("jie4",),
    "K": ("kai4",), "L": ("ai2", "le5"), "M": ("ai2", "mu5"), "N": ("en1",), "O": ("ou1",),
    "P": ("pi4",), "Q": ("kou4",), "R": ("a4", "er5"), "S": ("ai2", "si5"), "T": ("ti4",),
    "U": ("you1",), "V": ("wei1",), "W": ("da1", "bu5", "liu5"), "X": ("ai2", "ke4", "si5"),
    "Y": ("wai1",), "Z": ("zei4",),
}  # fmt: skip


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


@functools.lru_cache(maxsize=8192)
def _base_parts(base: str) -> tuple[str, str, str] | None:
    """(initial, final, zhuyin body) of a toneless base syllable, None if not Mandarin."""
    if base in _SPECIAL:
        return _SPECIAL[base]
    initial = to_initials(base, strict=True)
    final = to_finals(base, strict=True)
    if final == "i" and initial in _APICAL:
        # zhi/chi/shi/ri/zi/ci/si: final "i" like ji, the initial tells the mouth.
        return initial, final, _ZHUYIN_INITIALS[initial]
    if (
        (initial and initial not in _ZHUYIN_INITIALS)
        or final not in _ZHUYIN_FINALS
        or final == "er"
        or (final.startswith("v") and initial not in ("", "j", "q", "x", "n", "l"))
        or _respell(initial, final) != base
    ):
        return None
    return initial, final, _ZHUYIN_INITIALS.get(initial, "") + _ZHUYIN_FINALS[final]


def _normalize(syllable: str) -> str:
    return syllable.strip().lower().replace("u:", "v").replace("ü", "v")


@functools.lru_cache(maxsize=8192)
def syllable_parts(syllable: str) -> tuple[str, str, str]:
    """Strict initial, final and Taiwan-style Zhuyin of one TONE3 syllable.

    Parameters
    ----------
    syllable : str
        ``"zhong1"``, ``"de5"``, ``"lv4"``, ``"n2"``, or an r-suffixed ``"wanr2"``.
        A missing tone digit counts as tone 1.

    Returns
    -------
    (str, str, str)
        ``("zh", "ong", "ㄓㄨㄥ")``; r-suffixed syllables get final + ``"r"`` and
        a trailing ``ㄦ`` (``("", "uanr", "ㄨㄢˊㄦ")``); the neutral tone is a dot
        before the symbols (``"˙ㄉㄜ"``).

    Raises
    ------
    ValueError
        ``syllable`` is not a Mandarin syllable.
    """
    m = _INPUT_RE.match(_normalize(syllable))
    if not m:
        raise ValueError(f"not a Mandarin syllable: {syllable!r}")
    base, r, tone = m.group(1), m.group(2), m.group(3) or "1"
    parts = None
    if r and base + r in _SPECIAL:  # "er" itself, not an r-suffix
        parts, r = _SPECIAL[base + r], ""
    if parts is None:
        parts = _base_parts(base)
        if parts is None and r:  # "er" itself, not an r-suffix
            parts, r = _base_parts(base + r), ""
        if parts is None:
            raise ValueError(f"not a Mandarin syllable: {syllable!r}")
        if r:
            if parts[1] in ("er", "m", "n", "ng", "ê"):
                raise ValueError(f"not a Mandarin syllable: {syllable!r}")
            # 兒化: one syllable; for zhi-type syllables the apical vowel becomes "ir".
            parts = (parts[0], parts[1] + "r", parts[2])
    initial, final, body = parts
    mark = _ZHUYIN_TONES[tone]
    zhuyin = "˙" + body if tone == "5" else body + mark
    if r:
        zhuyin += "ㄦ"
    return initial, final, zhuyin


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
    return syllable_parts(pinyin_tone3)[2]


def is_syllable(syllable: str) -> bool:
    """Whether ``syllable`` (TONE3) is one this module can split."""
    try:
        syllable_parts(syllable)
    except ValueError:
        return False
    return True


@functools.lru_cache(maxsize=1)
def base_syllables() -> frozenset[str]:
    """Every toneless base syllable in pypinyin's character dictionary (~410 + nasals).

    Used by the tests to check that each one has an initial, final and Zhuyin.
    """
    from pypinyin.contrib.tone_convert import to_tone3
    from pypinyin.pinyin_dict import pinyin_dict

    bases = set()
    for readings in pinyin_dict.values():
        for r in readings.split(","):
            t3 = to_tone3(r.strip(), neutral_tone_with_five=True).replace("ü", "v")
            bases.add(t3.rstrip("12345"))
    return frozenset(b for b in bases if b)
