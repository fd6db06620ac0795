"""Toned pinyin syllables: their inventory and their spelling in the Baker phone set.

The neural voice was trained on the Baker corpus (Databaker's 10,000 Mandarin
sentences), whose phone set writes a syllable as an initial (``^`` for none)
and a final carrying the tone: ``zhong1`` is ``zh ong1``, ``yu2`` is ``^ v2``,
``zi3`` is ``z ii3``, ``zhi4`` is ``zh iii4``. This module converts any
syllable our text front end can produce into those tokens by rule, so the same
pinyin drives the voice and the lips, and lists the syllables a recorded pool
should hold.

Why by rule and not by looking up the model's own table: the table
(``baker_mapper.json``) lacks thirteen syllables pypinyin can give (``biang``,
``din``, ``wong``, ``m``, ``ê`` ...) and has no erhua entries; a rule covers
them all, and a test checks the rule agrees with the table wherever the table
has an entry.
"""

from __future__ import annotations

import functools
import re

__all__ = [
    "BAKER_FINALS",
    "BAKER_INITIALS",
    "parse_spoken",
    "baker_phones",
    "base_syllables",
    "toned_syllables",
]

#: Initials of the Baker phone set; ``^`` marks a zero initial.
BAKER_INITIALS = (
    "^", "b", "c", "ch", "d", "f", "g", "h", "j", "k", "l", "m", "n", "p", "q", "r", "s", "sh", "t",
    "x", "z", "zh",
)  # fmt: skip
#: Finals of the Baker phone set (each takes a tone digit 1-5).
BAKER_FINALS = (
    "a", "ai", "an", "ang", "ao", "e", "ei", "en", "eng", "er", "i", "ia", "ian", "iang", "iao", "ie",
    "ii", "iii", "in", "ing", "iong", "iou", "o", "ong", "ou", "u", "ua", "uai", "uan", "uang", "uei",
    "uen", "ueng", "uo", "v", "van", "ve", "vn",
)  # fmt: skip

# Longest first, so "zh" wins over "z".
_INITIALS = ("zh", "ch", "sh", "b", "p", "m", "f", "d", "t", "n", "l", "g", "k", "h", "j", "q", "x", "r", "z",
             "c", "s")
# Zero-initial spellings: y/w are spelling devices, not sounds.
_Y_FINALS = {"yi": "i", "ya": "ia", "yo": "iou", "ye": "ie", "yai": "ia", "yao": "iao", "you": "iou",
             "yan": "ian", "yin": "in", "yang": "iang", "ying": "ing", "yong": "iong", "yu": "v", "yue": "ve",
             "yuan": "van", "yun": "vn"}
_W_FINALS = {"wu": "u", "wa": "ua", "wo": "uo", "wai": "uai", "wei": "uei", "wan": "uan", "wen": "uen",
             "wang": "uang", "weng": "ueng", "wong": "ueng"}
# Written finals that abbreviate the full ones.
_ABBREVIATED = {"iu": "iou", "ui": "uei", "un": "uen"}
# Syllabic nasals and interjections, as the nearest syllable Baker knows (the
# same choice as the text front end's respelling): 嗯 n/ng -> en, 呣 m -> mu,
# 噷 hm -> hen, 哼 hng -> heng, 欸 ê -> ei, a lone erhua r -> er.
_SPECIAL = {"n": ("^", "en"), "ng": ("^", "en"), "m": ("m", "u"), "hm": ("h", "en"), "hng": ("h", "eng"),
            "ê": ("^", "ei"), "e^": ("^", "ei"), "r": ("^", "er"), "er": ("^", "er")}
_SPOKEN_RE = re.compile(r"^([a-zê^]+)([1-5])$")


def _normalize(reading: str) -> str:
    """Lower case, ``ü`` written ``v`` (``u:`` and ``ü`` both occur in the wild)."""
    return reading.strip().lower().replace("u:", "v").replace("ü", "v")


@functools.lru_cache(maxsize=8192)
def _split(base: str) -> tuple[str, str, bool] | None:
    """Baker (initial, final, erhua) of a toneless syllable, or None if it is not one."""
    if base in _SPECIAL:
        initial, final = _SPECIAL[base]
        return initial, final, False
    erhua = False
    if base.endswith("r") and len(base) > 1:
        # r-suffixed erhua (huar, wanr): the syllable, then Baker's er5, as the corpus labels it.
        inner = _split(base[:-1])
        if inner is None or inner[2]:
            return None
        return inner[0], inner[1], True
    if base in _Y_FINALS:
        return "^", _Y_FINALS[base], erhua
    if base in _W_FINALS:
        return "^", _W_FINALS[base], erhua
    initial = next((i for i in _INITIALS if base.startswith(i)), "")
    final = base[len(initial):]
    if not initial:
        # a, o, e, ai, ei, ao, ou, an, en, ang, eng, er: written as they are.
        return ("^", final, erhua) if final in BAKER_FINALS and final[0] in "aoe" else None
    if initial in ("j", "q", "x") and final.startswith("u"):
        final = "v" + final[1:]  # ju, que, xuan, jun: the u is ü
    final = _ABBREVIATED.get(final, final)
    if final == "ue":  # lue / nue: also ü
        final = "ve"
    if final == "i" and initial in ("z", "c", "s"):
        final = "ii"
    elif final == "i" and initial in ("zh", "ch", "sh", "r"):
        final = "iii"
    if final not in BAKER_FINALS:
        return None
    return initial, final, erhua


def parse_spoken(reading: str) -> tuple[str, str] | None:
    """Split a toned reading into (base, tone digit): ``"lv4"`` -> ``("lv", "4")``; None if malformed."""
    m = _SPOKEN_RE.match(_normalize(reading))
    return (m.group(1), m.group(2)) if m else None


def baker_phones(reading: str) -> tuple[str, ...] | None:
    """The Baker tokens of one toned syllable, or None if it is not Mandarin.

    Parameters
    ----------
    reading : str
        Pinyin with a tone digit, the way :attr:`Syllable.spoken` is written:
        ``"zhong1"``, ``"lv4"``, ``"yuan2"``, ``"huar1"``, ``"n2"``.

    Returns
    -------
    tuple of str or None
        ``("zh", "ong1")``; erhua adds Baker's ``"er5"``: ``("h", "ua1", "er5")``.

    Examples
    --------
    >>> baker_phones("yu2"), baker_phones("zhi4"), baker_phones("lve4")
    (('^', 'v2'), ('zh', 'iii4'), ('l', 've4'))
    """
    parsed = parse_spoken(reading)
    if parsed is None:
        return None
    base, tone = parsed
    split = _split(base)
    if split is None:
        return None
    initial, final, erhua = split
    return (initial, final + tone, "er5") if erhua else (initial, final + tone)


# Readings the text front end respells before they reach a voice (see _SPECIAL).
_RESPELLED = frozenset({"n", "ng", "m", "hm", "hng", "ê", "r"})


@functools.lru_cache(maxsize=1)
def _dictionary_readings() -> frozenset[str]:
    """Every toned reading in pypinyin's character dictionary, ``ü`` as ``v``, neutral tone 5."""
    from pypinyin.contrib.tone_convert import to_tone3
    from pypinyin.pinyin_dict import pinyin_dict

    readings: set[str] = set()
    for value in pinyin_dict.values():
        for reading in value.split(","):
            toned = _normalize(to_tone3(reading, neutral_tone_with_five=True))
            if not toned[-1:].isdigit():
                toned += "5"
            readings.add(toned)
    return frozenset(readings)


def base_syllables() -> tuple[str, ...]:
    """The toneless syllables the text front end can produce (about 420), sorted.

    Taken from pypinyin's dictionary, less the interjections the front end
    respells (``m``, ``n``, ``ê`` ...), so a pool covers exactly what is spoken.
    """
    bases = {parse_spoken(r)[0] for r in _dictionary_readings() if parse_spoken(r)}  # type: ignore[index]
    return tuple(sorted(b for b in bases if b not in _RESPELLED))


def toned_syllables() -> tuple[str, ...]:
    """Every toned syllable the text front end can produce, sorted (``"a1"`` ... ``"zuo5"``).

    The dictionary's readings, plus the tones that sandhi and weak syllables
    make of them: any syllable can be neutral (5), a third tone can become a
    second (3-3 sandhi), and 一 / 不 take tones 2 and 4.
    """
    out: set[str] = set()
    bases = set(base_syllables())
    for reading in _dictionary_readings():
        base, tone = reading[:-1], reading[-1]
        base = {"n": "en", "ng": "en", "m": "mu", "hm": "hen", "hng": "heng", "ê": "ei", "r": "er"}.get(base, base)
        if base not in bases and base not in {"en", "mu", "hen", "heng", "ei", "er"}:
            continue
        out.add(base + tone)
        out.add(base + "5")
        if tone == "3":
            out.add(base + "2")
    out.update({"yi1", "yi2", "yi4", "bu2", "bu4"})
    return tuple(sorted(out))
