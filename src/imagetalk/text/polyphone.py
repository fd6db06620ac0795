"""Dictionary readings of a run of Han characters, polyphones chosen in context.

Order of authority, strongest first:

1. the override table (``data/overrides.tsv``), phrases built from real sentences
   where pypinyin is wrong;
2. pypinyin's phrase dictionary, matched on the Simplified text;
3. the g2pM polyphone model (``text/g2pm.py``), a small BiLSTM trained on the CPP
   benchmark's training split, for polyphonic characters (more than one reading for
   the original character) that no phrase, override or context rule decides (the
   hybrid rule; ``use_g2pm=False`` turns it off). It reads each Han run as a sentence;
   :func:`prefetch` runs it on many runs in one batch, and its answers are cached. The
   model (and numpy) is loaded only when a run has such a polyphone: 你好 needs none;
4. pypinyin's single-character default.

Whatever wins must be a reading the *original* character can have (乾 -> 干 must
not borrow 幹's gan4): otherwise the original character's first reading is used.
"""

from __future__ import annotations

import functools
import threading
from collections import OrderedDict
from collections.abc import Iterable
from importlib import resources

from pypinyin import Style, lazy_pinyin, pinyin
from pypinyin.seg.simpleseg import seg as _pypinyin_seg

from imagetalk.text.readings import is_syllable

__all__ = ["allowed_readings", "read_run", "overrides", "prefetch"]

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


#: Model answers per Simplified run: for each character, its best readings (``()`` for
#: characters the model does not decide). Bounded like the run-plan cache.
_ANSWERS: OrderedDict[str, tuple[tuple[str, ...], ...]] = OrderedDict()
_ANSWERS_MAX = 4096
_ANSWERS_LOCK = threading.Lock()


def prefetch(runs: Iterable[tuple[str, str]]) -> None:
    """Ask the polyphone model, in one batch, about every run that will need it.

    Parameters
    ----------
    runs : iterable of (str, str)
        Han runs, Simplified and as typed. Runs whose polyphones the dictionary,
        the overrides and the rules all decide cost nothing, and need no model.
    """
    todo = [s for s, o in dict.fromkeys(runs) if _model_positions(s, o)]
    if todo:
        _ask(todo)


def _ask(runs: list[str]) -> None:
    """Run the model on the runs not asked yet and keep its answers."""
    from imagetalk.text.g2pm import polyphone_model

    model = polyphone_model()
    poly = model.polyphones
    with _ANSWERS_LOCK:
        todo = list(dict.fromkeys(r for r in runs if r not in _ANSWERS and not poly.isdisjoint(r)))
    if not todo:
        return
    positions = [[i for i, ch in enumerate(run) if ch in poly] for run in todo]
    answers = model.predict(todo, positions)
    with _ANSWERS_LOCK:
        for run, pos, best in zip(todo, positions, answers, strict=True):
            per_char: list[tuple[str, ...]] = [()] * len(run)
            for i, readings in zip(pos, best, strict=True):
                per_char[i] = readings
            _ANSWERS[run] = tuple(per_char)
        while len(_ANSWERS) > _ANSWERS_MAX:
            _ANSWERS.popitem(last=False)


def _model_answers(simplified: str) -> tuple[tuple[str, ...], ...]:
    with _ANSWERS_LOCK:
        answers = _ANSWERS.get(simplified)
    if answers is None:
        _ask([simplified])
        with _ANSWERS_LOCK:
            answers = _ANSWERS.get(simplified)
    return answers or ((),) * len(simplified)


@functools.lru_cache(maxsize=4096)
def _dictionary_pass(simplified: str) -> tuple[tuple[str, ...], tuple[bool, ...]]:
    """Readings from the phrase dictionary, the overrides and the context rules, and
    which characters these decided (inside a multi-character phrase, an override or a
    rule). Cached: :func:`prefetch` and :func:`read_run` ask for the same runs."""
    n = len(simplified)
    out = [""] * n
    decided = [False] * n
    pos = 0
    for word in _pypinyin_seg(simplified):
        readings = _word_readings(word)
        for k, r in enumerate(readings):
            if pos + k < n:
                out[pos + k] = r.replace("ü", "v") if r[-1:].isdigit() else ""
                decided[pos + k] = len(word) > 1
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
                    decided[i + k] = True
                i += length
                break
        else:
            i += 1

    for i in _context_rules(simplified, out, decided):
        decided[i] = True
    return tuple(out), tuple(decided)


def _model_positions(simplified: str, original: str) -> list[int]:
    """The characters the model is to decide: polyphonic in the original, not decided
    by the dictionary pass, and not a clause-final neutral particle (吧 ba5, 呢 ne5)."""
    out, decided = _dictionary_pass(simplified)
    n = len(simplified)
    return [i for i in range(n) if not decided[i] and len(allowed_readings(original[i])) > 1
            and not (i == n - 1 and out[i].endswith("5"))]  # fmt: skip


def read_run(simplified: str, original: str, use_g2pm: bool = True) -> list[str]:
    """TONE3 dictionary reading of each character of a Han run ("" if none).

    Parameters
    ----------
    simplified : str
        The run in Simplified characters (same length as ``original``).
    original : str
        The run as typed; restricts every reading to the original character's.
    use_g2pm : bool
        Ask the polyphone model about polyphonic characters that no phrase, override
        or rule covers.

    Returns
    -------
    list of str
        One reading per character, ``""`` for characters without any.
    """
    readings, _ = _dictionary_pass(simplified)
    out = list(readings)

    positions = _model_positions(simplified, original) if use_g2pm else []
    if positions:
        # Hybrid: pypinyin keeps every character inside a multi-character phrase, an
        # override or a context rule; the model decides only the remaining polyphones
        # (more than one reading for the original character), with its best reading
        # that the original character can have.
        answers = _model_answers(simplified)
        for i in positions:
            best = next((r for r in answers[i] if _ok(original[i], r)), None)
            if best is not None:
                out[i] = best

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


def _word_readings(word: str) -> tuple[str, ...]:
    """pypinyin's readings of one phrase-matched word; cached, words repeat a lot."""
    readings = lazy_pinyin(word, **_KW)
    if len(readings) != len(word):
        readings = [(lazy_pinyin(c, **_KW) or [""])[0] for c in word]
    return tuple(readings)


_SUBJECTS = set("你我他她它们就还也都总必须")
_DEGREE = set("很太真好更最非挺不这那多")
_ADVERB_DI = ("认真", "高兴", "努力", "仔细", "热情", "积极", "不断", "快速", "轻轻", "静静", "慢慢", "渐渐",
              "悄悄", "偷偷", "默默", "好好", "大声", "小心", "耐心", "开心", "飞快", "轻松", "逐渐", "突然")


def _counted_twice(s: str, i: int) -> bool:
    """Whether ``s[:i]`` ends in 一X一X (一步一步地走: an adverb, so 地 is de5)."""
    return i >= 4 and s[i - 4] == s[i - 2] == "一" and s[i - 3] == s[i - 1]


#: Adjectives read so after a degree word (很长, 太重, 这么重), where the character
#: alone would get its verb or other reading.
_ADJ_AFTER_DEGREE = {"长": "chang2", "重": "zhong4"}
_MEASURE_BEFORE = set("这那哪一两几每各某")  # 这种 zhong3 (a kind of), not 种菜 zhong4
_PRONOUNS = ("我们", "你们", "他们", "她们", "咱们", "我", "你", "他", "她", "您", "大家")


def _context_rules(s: str, out: list[str], in_phrase: list[bool]) -> list[int]:
    """Grammar the phrase dictionary cannot see, for characters outside phrases.

    Built from the everyday sentence sets (their development parts): 得 after a verb is
    the complement marker de5 (说得很快) but dei3 "must" after a subject (你得去); 地
    after an adverb is de5 (慢慢地说); an adjective after a degree word takes its
    adjective reading (很长 chang2, 很重 zhong4); 种 after a demonstrative or a number is
    the measure word zhong3 (这种); 教 before a person is the verb jiao1 (教我们).
    Returns the positions a rule decided.
    """
    n = len(s)
    ruled: list[int] = []
    for i, ch in enumerate(s):
        if in_phrase[i] or i == 0 or ch not in "得地长重种教":
            continue
        prev, nxt = s[i - 1], s[i + 1] if i + 1 < n else ""
        if ch == "得":
            if prev in _SUBJECTS and nxt and nxt not in _DEGREE and nxt not in "了到":
                out[i] = "dei3"
            else:
                out[i] = "de5"
        elif ch == "地" and (prev == s[i - 2 : i - 1] or s[max(0, i - 2) : i] in _ADVERB_DI or _counted_twice(s, i)):
            out[i] = "de5"
        elif ch in _ADJ_AFTER_DEGREE and (prev in _DEGREE or s[max(0, i - 2) : i] in ("这么", "那么", "多么")):
            out[i] = _ADJ_AFTER_DEGREE[ch]
        elif ch == "种" and prev in _MEASURE_BEFORE:
            out[i] = "zhong3"
        elif ch == "教" and s.startswith(_PRONOUNS, i + 1):
            out[i] = "jiao1"
        else:
            continue
        ruled.append(i)
    return ruled
