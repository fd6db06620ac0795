"""Coverage-guided fuzzing of the text front end, with atheris (libFuzzer).

What runs: the real front end, bytes and str paths alike. The first byte of an input picks the route and the
encoding; the rest is the text:

- route 0: ``decode_text(bytes, encoding)`` then ``to_items(str)`` (what ``imagetalk say --text-file`` does);
- route 1: ``to_items(bytes, encoding=...)``, which decodes by itself;
- route 2: ``to_items(str)`` of the bytes read as UTF-8 with ``surrogateescape`` (a command-line argument in
  a non-UTF-8 locale: lone surrogates U+DC80..U+DCFF);
- route 3: ``to_items(str)`` of the bytes read as UTF-16-LE with ``surrogatepass`` (any code point at all).

Encodings: automatic (UTF-16 BOM, UTF-8, cp950, big5hkscs), or forced utf-8, cp950, big5hkscs, utf-16,
latin-1, gb18030. Everything after decoding runs too: NFKC folding, numbers, dates and money read out,
OpenCC, polyphones (dictionary, overrides, g2pM), jieba words, erhua, letters, tone sandhi, pauses.

A crash is any exception other than :class:`imagetalk.errors.ImageTalkError` (``TextInputError``,
``SettingsError``), or a result that breaks the documented shape: ``decode_text`` gives a ``str``;
``to_items`` gives a non-empty tuple of ``Syllable``/``Pause`` that starts and ends with a syllable, never
has two pauses in a row, has pauses of positive, finite length, and syllables whose ``pinyin`` and
``spoken`` are a lower-case pinyin syllable with a tone digit 1-5 whose letters sandhi leaves alone.

Only ``imagetalk.text.*`` is instrumented (see ``_harness.import_instrumented``); pypinyin, jieba, OpenCC
and numpy are not, and logging is off (an unknown character would log a warning per input).

Run it from the repository root, one process, low priority, with the seeds in ``fuzz/corpus_text``::

    mkdir -p /tmp/fuzzlogs/text_corpus
    nice -n 19 python fuzz/fuzz_text.py /tmp/fuzzlogs/text_corpus fuzz/corpus_text \\
        -runs=1000000 -max_len=256 -timeout=30 -rss_limit_mb=4096 -print_final_stats=1 \\
        -artifact_prefix=fuzz/crashes/text- > /tmp/fuzzlogs/text.log 2>&1

Arguments go to libFuzzer (``-max_total_time=600`` instead of ``-runs``, ``-help=1`` for the list). The first
directory collects the new corpus (keep it out of the repository); ``-max_len`` keeps inputs short, which
is what keeps the rate up (a 4 kB text is about 100 ms instrumented). On a crash libFuzzer stops and writes
the input to ``fuzz/crashes/text-crash-*``; ``python fuzz/fuzz_text.py FILE`` replays it. Without atheris,
``python fuzz/fuzz_text.py --random N`` runs N random inputs through the same checks.
"""

from __future__ import annotations

import math
import re
import sys

import _harness

_ENCODINGS = (None, "utf-8", "cp950", "big5hkscs", "utf-16", "latin-1", "gb18030")
_ROUTES = 4
_READING = re.compile("[a-z]+[1-5]")
_api: dict[str, object] = {}


def _load() -> None:
    """Bind the functions under test (after instrumentation, so they are the instrumented ones)."""
    from imagetalk.errors import ImageTalkError
    from imagetalk.text.decode import decode_text
    from imagetalk.text.syllables import to_items
    from imagetalk.types import Pause, Syllable

    _api.update(error=ImageTalkError, decode=decode_text, to_items=to_items, Pause=Pause, Syllable=Syllable)


def _check_items(items: object, source: object) -> None:
    syllable, pause = _api["Syllable"], _api["Pause"]
    if not isinstance(items, tuple) or not items:
        raise AssertionError(f"to_items gave {items!r} for {source!r} without raising")
    if not isinstance(items[0], syllable) or not isinstance(items[-1], syllable):
        raise AssertionError(f"to_items gave a leading or trailing pause for {source!r}: {items!r}")
    last_was_pause = False
    for item in items:
        if isinstance(item, pause):
            if last_was_pause:
                raise AssertionError(f"two pauses in a row for {source!r}: {items!r}")
            if not (isinstance(item.seconds, float) and math.isfinite(item.seconds) and item.seconds > 0):
                raise AssertionError(f"pause of {item.seconds!r} s for {source!r}")
            if not isinstance(item.text, str):
                raise AssertionError(f"pause text {item.text!r} for {source!r}")
            last_was_pause = True
        elif isinstance(item, syllable):
            for reading in (item.pinyin, item.spoken):
                if not isinstance(reading, str) or not _READING.fullmatch(reading):
                    raise AssertionError(f"reading {reading!r} of {item!r} for {source!r}")
            if item.pinyin[:-1] != item.spoken[:-1]:
                raise AssertionError(f"sandhi changed more than the tone: {item!r} for {source!r}")
            if not all(isinstance(v, str) for v in (item.text, item.initial, item.final, item.zhuyin, item.word)):
                raise AssertionError(f"a field of {item!r} is not a str, for {source!r}")
            last_was_pause = False
        else:
            raise AssertionError(f"unexpected item {item!r} for {source!r}")


def check(data: bytes) -> None:
    """One input: ``data[0]`` picks route and encoding, ``data[1:]`` is the text."""
    if not _api:
        _load()
    if not data:
        return
    route = data[0] % _ROUTES
    encoding = _ENCODINGS[data[0] // _ROUTES % len(_ENCODINGS)]
    body = data[1:]
    error = _api["error"]
    try:
        if route == 0:
            text = _api["decode"](body, encoding)
            if not isinstance(text, str):
                raise AssertionError(f"decode_text returned {type(text).__name__} for {body!r}")
            source: object = text
        elif route == 1:
            source = body
        elif route == 2:
            source = body.decode("utf-8", "surrogateescape")
        else:
            source = body[: len(body) // 2 * 2].decode("utf-16-le", "surrogatepass")
        items = _api["to_items"](source, encoding=encoding) if route == 1 else _api["to_items"](source)
    except error:
        return
    _check_items(items, source)


def _random_input(rng) -> bytes:
    alphabet = "你好我是中文銀行長江一不兒了。，！？…— 0123456789ABCabc%$.:-/年月日\n\t\u200f\x00😀"
    if rng.random() < 0.5:
        text = "".join(rng.choice(alphabet) for _ in range(rng.randrange(40)))
        return bytes([rng.randrange(256)]) + text.encode(rng.choice(("utf-8", "utf-16", "cp950")), "replace")
    return rng.randbytes(rng.randrange(60))


def main() -> None:
    import logging

    logging.disable(logging.CRITICAL)
    if len(sys.argv) >= 3 and sys.argv[1] == "--random":
        _harness.random_inputs(check, int(sys.argv[2]), _random_input)
        return
    import atheris

    _harness.import_instrumented(("imagetalk.text",), ("imagetalk.text.syllables", "imagetalk.text.decode"))
    _load()
    for warm in ("你好，銀行行長說：一百二十元。".encode(), "AI 玩兒 2024年5月1日".encode("cp950")):
        check(b"\0" + warm)  # load the dictionaries, jieba and g2pM before fuzzing starts
    atheris.Setup(sys.argv, check)
    atheris.Fuzz()


if __name__ == "__main__":
    main()
