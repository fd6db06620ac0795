"""Arabic numbers, dates, times, money, phone numbers, units and sums as speakable Chinese.

The output is Chinese characters plus a *kind* for every character, which the
tone-sandhi step needs: 一 in ``"d"`` (digit strings: years, phone numbers) and
``"o"`` (ordinals: dates, times, 第N) keeps tone 1; in ``"n"`` (counted numbers)
it follows the usual rules before 百/千/萬.
Characters are written Traditional (點, 萬, 兩) and read on Simplified like all text.
"""

from __future__ import annotations

import re

__all__ = ["read_number", "read_cardinal", "spell_numbers"]

_DIGITS = "零一二三四五六七八九"
_GROUP_UNITS = ("", "萬", "億", "兆")

# Measure words after which a bare 2 is 兩 (兩個, 兩點); not 月/號/樓 etc., which are ordinals.
_LIANG_MEASURES = set(
    "個个位隻只本張张次天年條条件塊块杯歲岁種种頁页碗瓶把輛辆台臺部間间家份片場场雙双對对"
    "口棵朵首句課课節节層层周週倍項项輪轮趟遍分秒小公千萬万百億亿點点"
)
_ORDINAL_AFTER = set("月號号日樓楼期屆届")

_NUM = r"[0-9]{1,3}(?:,[0-9]{3})+(?:\.[0-9]+)?|[0-9]+(?:\.[0-9]+)?"
#: Units after a number, Taiwan's names (公尺, 公分, 公釐: the script the numbers are written in).
_UNITS = {
    "km/h": "公里每小時", "m/s": "公尺每秒", "km": "公里", "KM": "公里", "cm": "公分", "mm": "公釐",
    "kg": "公斤", "KG": "公斤", "mg": "毫克", "ml": "毫升", "mL": "毫升", "m": "公尺", "g": "公克",
}  # fmt: skip
_OPERATORS = {"+": "加", "-": "減", "×": "乘", "*": "乘", "÷": "除以", "=": "等於"}
# A sum with at least one of + × ÷ = (5-3=2, 1+1, 3×4): a lone 3-5 is a range, -5 a negative.
_ARITH = (rf"(?:{_NUM})(?:\s*[-+×*÷]\s*(?:{_NUM}))*\s*[+×*÷=]\s*(?:{_NUM})"
          rf"(?:\s*[-+×*÷=]\s*(?:{_NUM}))*")
_PATTERNS = [
    ("date", r"([0-9]{4})\s*[年/\-.]\s*([0-9]{1,2})\s*[月/\-.]\s*([0-9]{1,2})\s*([日號号])?"),
    ("monthday", r"([0-9]{1,2})月([0-9]{1,2})([日號号])"),
    ("time", r"(?<![0-9])([0-9]{1,2}):([0-9]{2})(?::([0-9]{2}))?(?![0-9])"),
    (
        "phone",
        r"\+?(?:[0-9]{1,3}[ \-])?\(?0[0-9]{1,3}\)?[ \-]?[0-9]{3,4}[ \-][0-9]{3,4}|09[0-9]{2}-?[0-9]{3}-?[0-9]{3}",
    ),
    ("money", r"(NT\$|NTD ?|US\$|USD ?|HK\$|RMB ?|CNY ?|\$|¥|€|£)\s*(" + _NUM + r")"),
    ("temp", r"(-)?(" + _NUM + r")(?:\s*[~〜]\s*(-)?(" + _NUM + r"))?\s*°\s*([CF](?![A-Za-z]))?"),
    ("measure", r"(" + _NUM + r")(?:\s*[~〜\-]\s*(" + _NUM + r"))?\s*(" + "|".join(_UNITS) + r")(?![A-Za-z])"),
    ("arith", _ARITH),
    ("range", r"(" + _NUM + r")(?:\s*[~〜]\s*|-)(" + _NUM + r")"),
    ("percent", r"(" + _NUM + r")\s*([%‰])"),
    ("number", r"(-)?(" + _NUM + r")"),
]
_SCAN_RE = re.compile("|".join(f"(?P<{name}>{pat})" for name, pat in _PATTERNS))
_INNER = {name: re.compile(pat) for name, pat in _PATTERNS}
_CURRENCY = {
    "NT$": ("新台幣", "元"), "NTD": ("新台幣", "元"), "US$": ("", "美元"), "USD": ("", "美元"),
    "HK$": ("港幣", "元"), "RMB": ("人民幣", "元"), "CNY": ("人民幣", "元"),
    "$": ("", "美元"), "¥": ("", "元"), "€": ("", "歐元"), "£": ("", "英鎊"),
}  # fmt: skip


def _read_digits(digits: str) -> str:
    """Digit by digit: ``"2024"`` -> ``"二零二四"``."""
    return "".join(_DIGITS[int(d)] for d in digits if d.isdigit())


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


def read_cardinal(n: int, liang: bool = True) -> str:
    """A non-negative integer below 10**16 the way it is counted.

    ``100010`` -> 十萬零一十. With ``liang`` a leading 2 before 百/千/萬/億 is 兩
    (兩百, 兩千, 兩萬: what speakers in both Taiwan and the Mainland say); 22 stays 二十二.
    """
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
    if out.startswith("一十"):
        out = out[1:]
    if liang and out.startswith("二") and len(out) > 1 and out[1] in "百千萬億兆":
        out = "兩" + out[1:]
    return out


def read_number(number: str, next_char: str = "") -> str:
    """Chinese reading of an Arabic number (``[0-9,.%]``) as it appears in text.

    Integers and decimals are counted (``123`` -> 一百二十三, ``3.14`` -> 三點一四,
    ``1,000`` -> 一千, ``50%`` -> 百分之五十). Digit strings that look like codes are
    read digit by digit: a leading zero (``0912``), a four-digit year before 年,
    seven or more digits not ending in 00 (phone numbers), or anything too long to
    count. A bare 2 before a measure word is 兩 (``2`` + ``個`` -> 兩).

    Parameters
    ----------
    number : str
        The digits as matched in the text.
    next_char : str
        The character after the number (``"年"`` makes a year, ``"個"`` a count).

    Returns
    -------
    str
        Chinese characters.
    """
    return "".join(c for c, _ in _read_number(number, next_char))


def _read_number(number: str, next_char: str) -> list[tuple[str, str]]:
    percent = number.endswith("%")
    number = number.rstrip("%").strip()
    grouped = "," in number
    number = number.replace(",", "")
    whole, _, fraction = number.partition(".")
    if not grouped and (
        (len(whole) > 1 and whole.startswith("0"))
        or (len(whole) == 4 and not fraction and not percent and next_char == "年")
        or (len(whole) >= 7 and not whole.endswith("00"))
        or len(whole) > 16
    ):
        out = [(c, "d") for c in _read_digits(whole)]
    else:
        n = int(whole)
        if n == 2 and not fraction and not percent and next_char in _LIANG_MEASURES:
            text = "兩"
        else:
            text = read_cardinal(n, liang=not fraction)
        out = [(c, "n") for c in text]
    if fraction:
        out += [("點", "n")] + [(c, "d") for c in _read_digits(fraction)]
    if percent:
        out = [(c, "n") for c in "百分之"] + out
    return out


def _ordinal(n: str) -> list[tuple[str, str]]:
    return [(c, "o") for c in read_cardinal(int(n), liang=False)]


def _time(h: str, m: str, s: str | None) -> list[tuple[str, str]] | None:
    if int(h) > 24 or int(m) > 59 or (s is not None and int(s) > 59):
        return None
    hour = "兩" if int(h) == 2 else read_cardinal(int(h), liang=False)
    out = [(c, "o") for c in hour + "點"]
    if int(m) or s:
        minute = ("零" if m.startswith("0") and int(m) else "") + read_cardinal(int(m), liang=False)
        out += [(c, "o") for c in minute + "分"]
    if s is not None and int(s):
        out += [(c, "o") for c in read_cardinal(int(s), liang=False) + "秒"]
    return out


def _convert(kind: str, text: str, next_char: str, prev_char: str) -> list[tuple[str, str]] | None:
    m = _INNER[kind].fullmatch(text)
    if m is None:
        return None
    if kind == "date":
        y, mo, d, suffix = m.groups()
        if not (1 <= int(mo) <= 12 and 1 <= int(d) <= 31):
            return None
        return (
            [(c, "d") for c in _read_digits(y)] + [("年", "o")] + _ordinal(mo) + [("月", "o")]
            + _ordinal(d) + [(suffix or "日", "o")]
        )  # fmt: skip
    if kind == "monthday":
        mo, d, suffix = m.groups()
        return _ordinal(mo) + [("月", "o")] + _ordinal(d) + [(suffix, "o")]
    if kind == "time":
        return _time(*m.groups())
    if kind == "phone":
        # Digit by digit; Taiwan reads 1 as yi1 (not the Mainland's yao1), 0 as 零.
        return [(c, "d") for c in _read_digits(text)]
    if kind == "money":
        sign, amount = m.groups()
        before, unit = _CURRENCY[sign.strip()]
        return [(c, "n") for c in before] + _read_number(amount, "元") + [(c, "n") for c in unit]
    if kind in _QUANTITIES:
        return _QUANTITIES[kind](m, next_char)
    sign, amount = m.groups()
    if len(amount) >= 3 and amount.isdigit() and prev_char.isascii() and prev_char.isalpha():
        return [(c, "d") for c in _read_digits(amount)]  # a model number: A380, RTX4090
    out = _read_number(amount, next_char)
    if prev_char == "第":
        out = [(c, "o") for c, _ in _read_number(amount, "")]
        out = [("二" if c == "兩" else c, k) for c, k in out]
    elif next_char in _ORDINAL_AFTER:
        out = [(c, "o") for c, _ in out]
    if sign and not (prev_char.isalnum() and prev_char.isascii()):
        out = _chars("零下" if next_char == "度" else "負") + out  # -5度: below zero
    return out


def _chars(text: str) -> list[tuple[str, str]]:
    return [(c, "n") for c in text]


def _percent(m: re.Match, next_char: str) -> list[tuple[str, str]]:
    if m.group(2) == "‰":
        return _chars("千分之") + _read_number(m.group(1), "")
    return _read_number(m.group(1) + "%", next_char)


def _temperature(m: re.Match, next_char: str) -> list[tuple[str, str]]:
    """-5.5°C -> 攝氏零下五點五度, 20~25°C -> 攝氏二十到二十五度, 30° -> 三十度."""
    sign, amount, sign2, amount2, scale = m.groups()
    out = _chars({"C": "攝氏", "F": "華氏"}.get(scale or "", ""))
    out += _chars("零下" if sign else "") + _read_number(amount, "")
    if amount2:
        out += _chars("到" + ("零下" if sign2 else "")) + _read_number(amount2, "")
    return out + _chars("度")


def _measure(m: re.Match, next_char: str) -> list[tuple[str, str]]:
    """3~5km -> 三到五公里, 2kg -> 兩公斤."""
    amount, amount2, unit = m.groups()
    reading = _UNITS[unit]
    out = _read_number(amount, reading[0])
    if amount2:
        out += _chars("到") + _read_number(amount2, reading[0])
    return out + _chars(reading)


def _range(m: re.Match, next_char: str) -> list[tuple[str, str]]:
    """3~5 and 3-5 -> 三到五 (2~3個 -> 兩到三個)."""
    return _read_number(m.group(1), next_char) + _chars("到") + _read_number(m.group(2), next_char)


def _arith(m: re.Match, next_char: str) -> list[tuple[str, str]]:
    """5-3=2 -> 五減三等於二, 3×4 -> 三乘四."""
    out: list[tuple[str, str]] = []
    for part in re.finditer(rf"{_NUM}|[-+×*÷=]", m.group(0)):
        text = part.group(0)
        if text in _OPERATORS:
            out += _chars(_OPERATORS[text])
        else:  # 1+1: a lone 一 keeps tone 1, as in a digit string
            out += [(c, "d" if c == "一" else k) for c, k in _read_number(text, "")]
    return out


_QUANTITIES = {"percent": _percent, "temp": _temperature, "measure": _measure, "range": _range, "arith": _arith}


def spell_numbers(flat: str) -> list[tuple[int, int, list[tuple[str, str]]]]:
    """Find the numbers in ``flat`` (NFKC-folded text) and their readings.

    Parameters
    ----------
    flat : str
        The text after NFKC (full-width digits are ASCII).

    Returns
    -------
    list of (start, end, [(char, kind), ...])
        Each match's span in ``flat`` and its Chinese characters with their kinds
        (``"d"`` digit string, ``"o"`` ordinal/date/time, ``"n"`` counted number).
    """
    out = []
    for m in _SCAN_RE.finditer(flat):
        kind = m.lastgroup
        assert kind is not None
        text = m.group(kind)
        next_char = flat[m.end() : m.end() + 1]
        prev_char = flat[m.start() - 1 : m.start()]
        reading = _convert(kind, text, next_char, prev_char)
        if reading is None:  # e.g. 25:99 is no time: read the numbers one by one
            reading = []
            for part in re.finditer(_NUM, text):
                reading += _read_number(part.group(), "")
        out.append((m.start(), m.end(), reading))
    return out
