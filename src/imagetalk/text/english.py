"""English words inside Chinese text, read the way Mandarin speakers say them.

The voices speak Mandarin syllables only, so a Latin word becomes Mandarin syllables:

1. the loanword table (``data/loanwords.tsv``: iPhone 愛瘋 ai4 feng1, Hello 哈囉 ha1 luo1),
   looked up exactly, then case-insensitively; a word in capitals of up to 3 letters
   must match a row exactly (OK, IG), else it is an acronym;
2. a plural or possessive of a listed word: the word, then si5 (Apps, iPhone's);
3. words with hyphens or apostrophes, part by part (Wi-Fi is listed; Zoom-in -> Zoom + in);
4. camelCase, part by part (iPhone would be i + Phone; YouTubeLive -> YouTube + Live);
5. capitals (USB, NASA) and single letters letter by letter with ``LETTER_READINGS``;
6. a compound of listed words of 3 letters or more (homepage -> home + page, were it not listed);
7. anything else letter by letter, and the caller is told (it warns, naming the word).

Each result is a list of *pieces* ``(start, end, readings)``: the characters
``word[start:end]`` are shown on the first syllable of the piece, and the pieces
cover the word exactly, so the texts of a word's syllables join to the word.
"""

from __future__ import annotations

import functools
import re
from importlib import resources

from imagetalk.text.readings import LETTER_READINGS, is_syllable

__all__ = ["read_word", "loanwords", "WORD_JOINERS"]

#: Characters that join letters into one word when a letter follows (Wi-Fi, don't).
WORD_JOINERS = "-'’"

Piece = tuple[int, int, tuple[str, ...]]

_CAMEL_RE = re.compile(r"[A-Z]+(?=[A-Z][a-z])|[A-Z]?[a-z]+|[A-Z]+")
_PLURAL = ("si5",)


@functools.lru_cache(maxsize=1)
def loanwords() -> dict[str, tuple[str, ...]]:
    """The loanword table: word as written in the table -> TONE3 syllables.

    Raises
    ------
    ValueError
        A row without three columns or with a syllable that is not Mandarin.
    """
    text = resources.files("imagetalk.text").joinpath("data/loanwords.tsv").read_text(encoding="utf-8")
    table: dict[str, tuple[str, ...]] = {}
    for n, line in enumerate(text.splitlines(), 1):
        if not line.strip() or line.startswith("#"):
            continue
        cols = line.split("\t")
        if len(cols) < 3:
            raise ValueError(f"loanwords.tsv line {n}: expected word<TAB>characters<TAB>pinyin")
        readings = tuple(cols[2].split())
        bad = [r for r in readings if not is_syllable(r)]
        if not readings or bad:
            raise ValueError(f"loanwords.tsv line {n}: {cols[0]!r} has no Mandarin reading {bad}")
        table[cols[0]] = readings
    return table


@functools.lru_cache(maxsize=1)
def _folded() -> dict[str, tuple[str, ...]]:
    table = loanwords()
    folded = {w.lower(): r for w, r in table.items()}
    folded.update({w.lower(): r for w, r in table.items() if w == w.lower()})  # lower-case rows win
    return folded


def _lookup(word: str) -> tuple[str, ...] | None:
    exact = loanwords().get(word)
    if exact is not None:
        return exact
    if word.isupper() and len(word) <= 3:
        return None  # IT, AM, US: acronyms unless listed in capitals
    return _folded().get(word.lower().replace("’", "'"))


def _spell(word: str, start: int = 0) -> list[Piece]:
    return [(start + i, start + i + 1, LETTER_READINGS[c.upper()]) for i, c in enumerate(word) if c.isalpha()]


def _compound(word: str) -> list[tuple[int, int]] | None:
    """The fewest listed parts of 3+ letters that make ``word`` (lower case), or None."""
    n = len(word)
    best: list[list[tuple[int, int]] | None] = [None] * (n + 1)
    best[0] = []
    folded = _folded()
    for end in range(3, n + 1):
        for start in range(0, end - 2):
            prev = best[start]
            known = prev is not None and word[start:end] in folded
            if known and (best[end] is None or len(prev) + 1 < len(best[end])):  # type: ignore[arg-type]
                best[end] = [*prev, (start, end)]  # type: ignore[misc]
    return best[n]


@functools.lru_cache(maxsize=4096)
def read_word(word: str) -> tuple[tuple[Piece, ...], bool]:
    """The Mandarin syllables of one Latin word, in pieces.

    Parameters
    ----------
    word : str
        ASCII letters, possibly joined by ``-`` or ``'`` (after NFKC).

    Returns
    -------
    (pieces, spelled)
        ``pieces`` as ``(start, end, readings)`` covering ``word``; ``spelled`` is True
        when (part of) the word was unknown and spelled letter by letter.

    Examples
    --------
    >>> read_word("iPhone")
    (((0, 6, ('ai4', 'feng1')),), False)
    >>> read_word("USB")[0][1]
    (1, 2, ('ai2', 'si5'))
    """
    pieces, spelled = _read(word, 0)
    return tuple(pieces), spelled


def _read(word: str, offset: int) -> tuple[list[Piece], bool]:
    found = _lookup(word)
    if found is not None:
        return [(offset, offset + len(word), found)], False
    lower = word.lower()
    for suffix in ("'s", "’s", "s", "es"):
        stem = word[: -len(suffix)]
        if lower.endswith(suffix) and len(stem) >= 2 and (found := _lookup(stem)) is not None:
            return [(offset, offset + len(word), found + _PLURAL)], False
    for parts in (_joined_parts(word), _camel_parts(word)):
        if len(parts) > 1:
            return _read_parts(word, offset, parts)
    if word.isupper() or len(word) == 1:
        return _spell(word, offset), False
    compound = _compound(lower) if len(lower) <= 40 else None  # quadratic: words, not letter soup
    if compound and len(compound) > 1:
        return [(offset + a, offset + b, _folded()[lower[a:b]]) for a, b in compound], False
    return _spell(word, offset), True


def _joined_parts(word: str) -> list[tuple[int, int]]:
    """Spans of the parts between joiners; each joiner goes with the part after it."""
    spans = []
    start = 0
    for m in re.finditer(f"[{WORD_JOINERS}]", word):
        spans.append((start, m.start()))
        start = m.start()
    spans.append((start, len(word)))
    return spans


def _camel_parts(word: str) -> list[tuple[int, int]]:
    """camelCase parts, neighbours merged greedily where the table lists them together
    (YouTubeLive -> YouTube + Live, not You + Tube + Live)."""
    spans = [m.span() for m in _CAMEL_RE.finditer(word)]
    if not spans or spans[0][0] != 0 or spans[-1][1] != len(word):
        return [(0, len(word))]
    merged = []
    i = 0
    while i < len(spans):
        last = min(len(spans), i + 4)  # table words have at most 4 camelCase parts
        j = next((j for j in range(last, i + 1, -1) if _lookup(word[spans[i][0] : spans[j - 1][1]])), i + 1)
        merged.append((spans[i][0], spans[j - 1][1]))
        i = j
    return merged


def _read_parts(word: str, offset: int, parts: list[tuple[int, int]]) -> tuple[list[Piece], bool]:
    pieces: list[Piece] = []
    spelled = False
    for a, b in parts:
        part = word[a:b]
        lead = len(part) - len(part.lstrip(WORD_JOINERS))
        sub, unknown = _read(part[lead:], offset + a + lead) if part[lead:] else ([], False)
        if sub and lead:  # the joiner is shown with the part after it
            sub[0] = (offset + a, *sub[0][1:])
        pieces.extend(sub)
        spelled = spelled or unknown
    return pieces, spelled
