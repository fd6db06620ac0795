"""Coverage-guided fuzzing of the text front end (``decode_text`` then ``to_items``), with atheris.

Run: ``python fuzz/fuzz_text.py -atheris_runs=1000000`` (or ``-max_total_time=600``); extra arguments go to
libFuzzer. Any exception other than our own :class:`imagetalk.errors.ImageTalkError` is a crash: libFuzzer
stops and writes the input to ``crash-*``. Without atheris, ``--random N`` runs N random inputs instead.
"""

from __future__ import annotations

import random
import sys

_ENCODINGS = (None, "utf-8", "cp950", "big5hkscs", "utf-16", "latin-1")


def check(data: bytes) -> None:
    """One input: the first byte picks the forced encoding, the rest is the file's bytes."""
    from imagetalk.errors import ImageTalkError
    from imagetalk.text.decode import decode_text
    from imagetalk.text.syllables import to_items
    from imagetalk.types import Pause, Syllable

    if not data:
        return
    encoding = _ENCODINGS[data[0] % len(_ENCODINGS)]
    try:
        text = decode_text(data[1:], encoding)
    except ImageTalkError:
        return
    if not isinstance(text, str):
        raise AssertionError(f"decode_text returned {type(text).__name__}")
    try:
        items = to_items(text)
    except ImageTalkError:
        return
    if not items or not any(isinstance(item, Syllable) for item in items):
        raise AssertionError(f"to_items gave no syllable for {text!r} without raising")
    for item in items:
        if not isinstance(item, (Syllable, Pause)):
            raise AssertionError(f"unexpected item {item!r}")


def _random_inputs(count: int, seed: int = 0) -> None:
    rng = random.Random(seed)
    alphabet = "你好我是中文銀行長江一不。，！？ 0123456789ABCabc%$.:-/\n\t\u200f\x00😀"
    for n in range(count):
        if rng.random() < 0.5:
            data = bytes([rng.randrange(256)]) + "".join(rng.choice(alphabet) for _ in range(rng.randrange(40))
                                                          ).encode(rng.choice(("utf-8", "utf-16")), "replace")
        else:
            data = rng.randbytes(rng.randrange(60))
        check(data)
        if n % 100000 == 0:
            print(f"{n} inputs", file=sys.stderr, flush=True)
    print(f"{count} random inputs, 0 crashes", file=sys.stderr)


def main() -> None:
    if len(sys.argv) >= 3 and sys.argv[1] == "--random":
        _random_inputs(int(sys.argv[2]))
        return
    import atheris

    with atheris.instrument_imports(include=["imagetalk"]):
        import imagetalk.text.decode  # noqa: F401
        import imagetalk.text.syllables  # noqa: F401
    check("你好".encode())  # warm the dictionaries before fuzzing starts
    atheris.Setup(sys.argv, check)
    atheris.Fuzz()


if __name__ == "__main__":
    main()
