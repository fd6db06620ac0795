"""Dictionary readings of a run of Han characters, polyphones chosen in context.

Order of authority, strongest first:

1. the override table (``data/overrides.tsv``), phrases built from real sentences
   where pypinyin is wrong;
2. pypinyin's phrase dictionary, matched on the Simplified text;
3. optionally (``g2pm=True``) g2pM, a small BiLSTM, for polyphonic characters (more
   than one reading for the original character) that no phrase, override or context
   rule decides; run once per Han run that has such a character (the hybrid rule);
4. pypinyin's single-character default.

Whatever wins must be a reading the *original* character can have (乾 -> 干 must
not borrow 幹's gan4): otherwise the original character's first reading is used.
"""

from __future__ import annotations

import functools
import logging
from importlib import resources

from pypinyin import Style, lazy_pinyin, pinyin
from pypinyin.seg.simpleseg import seg as _pypinyin_seg

from imagetalk.text.readings import is_syllable

__all__ = ["allowed_readings", "read_run", "overrides", "g2pm_available"]

_log = logging.getLogger(__name__)
_KW = {"style": Style.TONE3, "neutral_tone_with_five": True, "strict": True}


@functools.lru_cache(maxsize=65536)
def allowed_readings(char: str) -> tuple[str, ...]:
    """All TONE3 readings pypinyin lists for one character (first = most common)."""
    readings = pinyin(char, heteronym=True, **_KW)[0]
    return tuple(r.replace("ü", "v") for r in readings if r[-1:].isdigit())


def _ok(char: str, reading: str) -> bool:
    """Whether ``reading`` is possible for ``char``; a neutral tone always is."""
    allowed = allowed_readings(char)
    if not allowed or reading in allowed:
        return True
    return reading.endswith("5") and any(a[:-1] == reading[:-1] for a in allowed)


@functools.lru_cache(maxsize=1)
def overrides() -> dict[str, tuple[str, ...]]:
    """The override table: Simplified phrase -> TONE3 reading of each character."""
    table: dict[str, tuple[str, ...]] = {}
    text = resources.files("imagetalk.text").joinpath("data/overrides.tsv").read_text(encoding="utf-8")
    for n, line in enumerate(text.splitlines(), 1):
        line = line.split("#", 1)[0].rstrip()
        if not line:
            continue
        phrase, readings = line.split("\t")[:2]
        parts = tuple(readings.split())
        if len(parts) != len(phrase):
            raise ValueError(f"overrides.tsv line {n}: {phrase!r} has {len(phrase)} characters, {len(parts)} readings")
        table[phrase] = parts
    return table


@functools.lru_cache(maxsize=1)
def _override_lengths() -> tuple[int, ...]:
    return tuple(sorted({len(k) for k in overrides()}, reverse=True))


@functools.lru_cache(maxsize=1)
def _g2pm():
    try:
        from g2pM import G2pM
    except ImportError:
        return None
    return G2pM()


def g2pm_available() -> bool:
    """Whether the optional g2pM model is installed."""
    return _g2pm() is not None


@functools.lru_cache(maxsize=1)
def _g2pm_chars() -> frozenset[str]:
    model = _g2pm()
    return frozenset(k for k, v in model.cedict.items() if len(v) > 1) if model else frozenset()


def read_run(simplified: str, original: str, use_g2pm: bool = False) -> list[str]:
    """TONE3 dictionary reading of each character of a Han run ("" if none).

    Parameters
    ----------
    simplified : str
        The run in Simplified characters (same length as ``original``).
    original : str
        The run as typed; restricts every reading to the original character's.
    use_g2pm : bool
        Ask g2pM for polyphonic characters that no phrase, override or rule covers.

    Returns
    -------
    list of str
        One reading per character, ``""`` for characters without any.
    """
    n = len(simplified)
    out = [""] * n
    in_phrase = [False] * n
    pos = 0
    for word in _pypinyin_seg(simplified):
        readings = _word_readings(word)
        for k, r in enumerate(readings):
            if pos + k < n:
                out[pos + k] = r.replace("ü", "v") if r[-1:].isdigit() else ""
                in_phrase[pos + k] = len(word) > 1
        pos += len(word)

    table = overrides()
    lengths = _override_lengths()
    i = 0
    while i < n:
        for length in lengths:
            parts = table.get(simplified[i : i + length]) if i + length <= n else None
            if parts:
                for k, r in enumerate(parts):
                    if r != "-":
                        out[i + k] = r
                    in_phrase[i + k] = True
                i += length
                break
        else:
            i += 1

    ruled = _context_rules(simplified, out, in_phrase)

    if use_g2pm and _g2pm() is not None:
        # Hybrid: pypinyin keeps every character inside a multi-character phrase, an
        # override or a context rule; g2pM decides only the remaining polyphones (more
        # than one reading for the original character), one model call per run.
        poly = _g2pm_chars()
        if _PROTECT_RULES:
            for i in ruled:
                in_phrase[i] = True
        todo = [
            i for i in range(n)
            if not in_phrase[i] and simplified[i] in poly and len(allowed_readings(original[i])) > 1
            and not (i == n - 1 and out[i].endswith("5"))  # clause-final particle: 吧 ba5, 呢 ne5
        ]  # fmt: skip
        if todo:
            _g2pm_fill(simplified, todo, out)

    for i, (s_ch, o_ch) in enumerate(zip(simplified, original, strict=True)):
        if out[i] and not is_syllable(out[i]):  # pypinyin echoes some rare characters back
            out[i] = next((a for a in allowed_readings(o_ch) if is_syllable(a)), "")
        r = out[i]
        if o_ch != s_ch and r and not _ok(o_ch, r):
            allowed = allowed_readings(o_ch)
            out[i] = allowed[0] if allowed else r
        elif not r and o_ch != s_ch:
            out[i] = next((a for a in allowed_readings(o_ch) if is_syllable(a)), "")
    return out


@functools.lru_cache(maxsize=65536)
def _word_readings(word: str) -> tuple[str, ...]:
    """pypinyin's readings of one phrase-matched word; cached, words repeat a lot."""
    readings = lazy_pinyin(word, **_KW)
    if len(readings) != len(word):
        readings = [(lazy_pinyin(c, **_KW) or [""])[0] for c in word]
    return tuple(readings)


#: Whether g2pM leaves characters decided by a context rule alone (hybrid rule).
_PROTECT_RULES = True
_SUBJECTS = set("你我他她它们就还也都总必须")
_DEGREE = set("很太真好更最非挺不这那多")
_ADVERB_DI = ("认真", "高兴", "努力", "仔细", "热情", "积极", "不断", "快速", "轻轻", "静静", "慢慢", "渐渐",
              "悄悄", "偷偷", "默默", "好好", "大声", "小心", "耐心", "开心", "飞快", "轻松", "逐渐", "突然")


def _context_rules(s: str, out: list[str], in_phrase: list[bool]) -> list[int]:
    """Grammar the phrase dictionary cannot see, for characters outside phrases.

    Built from the everyday sentence set: 得 after a verb is the complement marker
    de5 (说得很快) but dei3 "must" after a subject (你得去); 地 after an adverb is de5
    (慢慢地说); 长 after a degree word is the adjective chang2 (很长).
    Returns the positions a rule decided.
    """
    n = len(s)
    ruled: list[int] = []
    for i, ch in enumerate(s):
        if in_phrase[i] or i == 0 or ch not in "得地长":
            continue
        prev, nxt = s[i - 1], s[i + 1] if i + 1 < n else ""
        if ch == "得":
            if prev in _SUBJECTS and nxt and nxt not in _DEGREE and nxt not in "了到":
                out[i] = "dei3"
            else:
                out[i] = "de5"
        elif ch == "地" and (prev == s[i - 2 : i - 1] or s[max(0, i - 2) : i] in _ADVERB_DI):
            out[i] = "de5"
        elif ch == "长" and prev in _DEGREE:
            out[i] = "chang2"
        else:
            continue
        ruled.append(i)
    return ruled


def _g2pm_fill(simplified: str, todo: list[int], out: list[str]) -> None:
    """Replace ``out[i]`` for ``i`` in ``todo`` by g2pM's prediction where allowed.

    One model call on the whole run (the BiLSTM sees the clause; its cost grows
    linearly with the run and is paid only for runs that have such a character).
    """
    model = _g2pm()
    try:
        preds = model(simplified, char_split=True, tone=True)
    except Exception as err:  # a model failure must not stop speech
        _log.warning("g2pM failed on %r: %s", simplified[:40], err)
        return
    if len(preds) != len(simplified):
        return
    for i in todo:
        pred = preds[i].replace("u:", "v").replace("ü", "v")
        if pred[-1:].isdigit() and _ok(simplified[i], pred):
            out[i] = pred
