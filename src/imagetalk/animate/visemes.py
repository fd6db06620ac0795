"""Pinyin initials and finals to the basic mouth shapes (paper §3.2-§3.3).

Nine basic shapes plus the neutral ``rest`` face cover every Mandarin
syllable. A compound final becomes a sequence of shapes (``iao`` is spread,
open, round). Only the lip initials b p m f get a shape of their own, formed
before the sound; every other initial dissolves into its final, because the
tongue makes it, not the lips (paper §3.3).
"""

from __future__ import annotations

__all__ = ["SHAPES", "viseme", "final_shapes"]

#: The basic mouth shapes, in the order of the Mandarin viseme table.
SHAPES: tuple[str, ...] = (
    "rest",  # neutral face, lips together and relaxed (silence)
    "closed",  # lips pressed together (b p m), formed before the sound
    "lip_teeth",  # lower lip tucked under the upper teeth (f), formed before the sound
    "teeth",  # teeth nearly together, lips relaxed (d t n l g k h z c s, final -n)
    "teeth_forward",  # teeth nearly together, lips pushed forward (zh ch sh r j q x)
    "open",  # jaw wide open (a)
    "mid",  # half open, relaxed (e, er, ei)
    "spread",  # lips spread sideways, small opening (i)
    "round",  # rounded, mid opening (o)
    "round_close",  # tightly rounded, small opening (u, ü)
)

_LIP_INITIALS = {"b": "closed", "p": "closed", "m": "closed", "f": "lip_teeth"}

# Finals as sequences of shapes. The written final after strict pinyin splitting:
# ü is "v", and iou/uei/uen are spelled out.
_FINALS: dict[str, tuple[str, ...]] = {
    "a": ("open",),
    "ai": ("open", "spread"),
    "an": ("open", "teeth"),
    "ang": ("open",),
    "ao": ("open", "round"),
    "o": ("round",),
    "ou": ("round", "round_close"),
    "ong": ("round_close",),
    "e": ("mid",),
    "ei": ("mid", "spread"),
    "en": ("mid", "teeth"),
    "eng": ("mid",),
    "er": ("mid",),
    "ê": ("mid",),
    "i": ("spread",),
    "ia": ("spread", "open"),
    "ian": ("spread", "open", "teeth"),
    "iang": ("spread", "open"),
    "iao": ("spread", "open", "round"),
    "ie": ("spread", "mid"),
    "in": ("spread", "teeth"),
    "ing": ("spread",),
    "iong": ("spread", "round_close"),
    "iou": ("spread", "round", "round_close"),
    "u": ("round_close",),
    "ua": ("round_close", "open"),
    "uai": ("round_close", "open", "spread"),
    "uan": ("round_close", "open", "teeth"),
    "uang": ("round_close", "open"),
    "uei": ("round_close", "mid", "spread"),
    "uen": ("round_close", "mid", "teeth"),
    "ueng": ("round_close", "mid"),
    "uo": ("round_close", "round"),
    "v": ("round_close",),
    "ve": ("round_close", "mid"),
    "van": ("round_close", "open", "teeth"),
    "vn": ("round_close", "teeth"),
    # Syllabic nasals (嗯 n, ng; 呣 m).
    "n": ("teeth",),
    "ng": ("mid",),
    "m": ("closed",),
}

# After these initials a written "i" is the apical vowel of zhi/chi/shi/ri and
# zi/ci/si: the teeth stay nearly closed instead of the lips spreading.
_APICAL_I = {
    "zh": "teeth_forward",
    "ch": "teeth_forward",
    "sh": "teeth_forward",
    "r": "teeth_forward",
    "z": "teeth",
    "c": "teeth",
    "s": "teeth",
}

# Aliases a looser pinyin splitter may produce.
_FINAL_ALIASES = {"iu": "iou", "ui": "uei", "un": "uen", "ue": "ve", "ü": "v", "üe": "ve", "üan": "van",
                  "ün": "vn"}


def final_shapes(final: str, initial: str = "") -> tuple[str, ...]:
    """Shapes of a pinyin final, in the order the mouth makes them.

    Parameters
    ----------
    final : str
        Strict pinyin final without tone, ü written ``v``.
    initial : str
        The syllable's initial; it decides whether ``i`` is the apical vowel.

    Returns
    -------
    tuple of str
        One to three names from :data:`SHAPES`.

    Examples
    --------
    >>> final_shapes("iao")
    ('spread', 'open', 'round')
    >>> final_shapes("i", initial="zh")
    ('teeth_forward',)
    """
    final = _FINAL_ALIASES.get(final, final)
    if final in ("i", "-i") and initial in _APICAL_I:
        return (_APICAL_I[initial],)
    if final in _FINALS:
        return _FINALS[final]
    # An unknown spelling: fall back on its vowel nucleus so speech still moves the lips.
    for vowel, shapes in (("a", ("open",)), ("o", ("round",)), ("e", ("mid",)), ("u", ("round_close",)),
                          ("v", ("round_close",)), ("i", ("spread",))):
        if vowel in final:
            return shapes
    return ("mid",)


def viseme(initial: str, final: str) -> tuple[str, ...]:
    """The key frames F1..Fn of one syllable (paper §3.3).

    Parameters
    ----------
    initial, final : str
        Strict pinyin initial (``""`` if none) and final.

    Returns
    -------
    tuple of str
        The lip initial's shape, if any, followed by the final's shapes.

    Examples
    --------
    >>> viseme("b", "a")
    ('closed', 'open')
    >>> viseme("d", "a")
    ('open',)
    >>> viseme("x", "iao")
    ('spread', 'open', 'round')
    """
    shapes = final_shapes(final, initial)
    lip = _LIP_INITIALS.get(initial)
    return (lip, *shapes) if lip else shapes
