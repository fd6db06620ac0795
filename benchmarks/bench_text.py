"""Text-stage benchmark: CPP polyphone accuracy, everyday-sentence accuracy, speed, memory.

Run: ``python benchmarks/bench_text.py [--g2pm] [--limit N]``. Prints a table.
"""

from __future__ import annotations

import argparse
import time
import tracemalloc
from pathlib import Path

from imagetalk.text.syllables import _analyze, _run_plan, to_items
from imagetalk.types import Syllable

ROOT = Path(__file__).resolve().parents[1]
CPP_DIR = Path("/work/shared/data/cpp")
EVERYDAY = ROOT / "tests" / "fixtures" / "text" / "everyday.tsv"


def cpp_accuracy(use_g2pm: bool, limit: int | None = None) -> tuple[float, int]:
    """Share of CPP test sentences whose target character gets the gold ``pinyin``."""
    sents = (CPP_DIR / "test.sent").read_text(encoding="utf-8").splitlines()[:limit]
    labels = (CPP_DIR / "test.lb").read_text(encoding="utf-8").splitlines()[:limit]
    correct = 0
    for raw, label in zip(sents, labels, strict=True):
        target = raw.index("\u2581")
        gold = label.strip().replace("u:", "v").replace("ü", "v")
        items, _ = _analyze(raw.replace("\u2581", ""), use_g2pm=use_g2pm)
        got = [it.pinyin for it, src in items if isinstance(it, Syllable) and src == target]
        correct += bool(got) and got[0] == gold
    return correct / len(sents), len(sents)


def everyday_accuracy(use_g2pm: bool) -> dict[str, tuple[float, int]]:
    """Syllable accuracy of ``spoken`` on the everyday set: development, held-out, all."""
    counts = {"dev": [0, 0], "held-out": [0, 0]}
    part = "dev"
    for line in EVERYDAY.read_text(encoding="utf-8").splitlines():
        if line.startswith("#"):
            part = "held-out" if line.strip() == "# held-out" else part
            continue
        sentence, gold = line.split("\t")
        gold_syls = gold.split()
        got = [it.spoken for it, _ in _analyze(sentence, use_g2pm=use_g2pm)[0] if isinstance(it, Syllable)]
        counts[part][1] += len(gold_syls)
        if len(got) == len(gold_syls):
            counts[part][0] += sum(a == b for a, b in zip(got, gold_syls, strict=True))
    ok = sum(c[0] for c in counts.values())
    total = sum(c[1] for c in counts.values())
    out = {k: (c[0] / c[1], c[1]) for k, c in counts.items()}
    out["all"] = (ok / total, total)
    return out


def _timed(text: str, use_g2pm: bool) -> tuple[float, float]:
    _run_plan.cache_clear()  # cold: only repetitions inside the text itself hit the cache
    t = time.perf_counter()
    items, _ = _analyze(text, use_g2pm=use_g2pm)
    dt = time.perf_counter() - t
    n = sum(isinstance(it, Syllable) for it, _ in items)
    return n / dt, dt


def speed(use_g2pm: bool) -> tuple[float, float]:
    """(syllables per second, seconds) for a 10,000-character everyday text.

    The text is the everyday sentences repeated (each about 8 times), so per-run
    caching helps as it does on real text with recurring phrases; see
    :func:`speed_unique` for text without repetition.
    """
    lines = [ln.split("\t")[0] for ln in EVERYDAY.read_text(encoding="utf-8").splitlines() if not ln.startswith("#")]
    text = "".join(lines)
    text = (text * (10000 // len(text) + 1))[:10000]
    _analyze("暖機。", use_g2pm=use_g2pm)
    return _timed(text, use_g2pm)


def speed_unique(use_g2pm: bool) -> tuple[float, float]:
    """(syllables per second, seconds) for 10,000 characters of distinct CPP sentences
    (Wikipedia prose, a polyphone in every sentence: the hard case for g2pM)."""
    sents = (CPP_DIR / "test.sent").read_text(encoding="utf-8").splitlines()[2000:2400]
    text = "".join(s.replace("\u2581", "") for s in sents)[:10000]
    _analyze("暖機。", use_g2pm=use_g2pm)
    return _timed(text, use_g2pm)


def memory_kib(length: int) -> tuple[float, float]:
    """(output KiB, peak KiB beyond the output) of ``to_items`` on ``length`` characters."""
    lines = [ln.split("\t")[0] for ln in EVERYDAY.read_text(encoding="utf-8").splitlines() if not ln.startswith("#")]
    base = "".join(lines)
    text = (base * (length // len(base) + 1))[:length]
    to_items(text)  # warm caches: count what one call keeps and needs
    tracemalloc.start()
    items = to_items(text)
    current, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    del items
    return current / 1024, (peak - current) / 1024


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--limit", type=int, default=None, help="only the first N CPP sentences")
    args = ap.parse_args()
    rows = []
    for use in (False, True):
        name = "pypinyin+overrides" + (" +g2pM hybrid" if use else "")
        cpp, n = cpp_accuracy(use, args.limit)
        ev = everyday_accuracy(use)
        sps, t10k = speed(use)
        usps, ut10k = speed_unique(use)
        rows.append((name, cpp, n, ev, sps, t10k, usps, ut10k))
    print(f"{'config':30} {'CPP':>8} {'every-dev':>10} {'held-out':>9} {'all':>7} {'syl/s':>9} {'10k chars':>9}"
          f" {'unique syl/s':>12} {'10k':>6}")
    for name, cpp, _n, ev, sps, t10k, usps, ut10k in rows:
        print(f"{name:30} {cpp:8.2%} {ev['dev'][0]:10.2%} {ev['held-out'][0]:9.2%} {ev['all'][0]:7.2%}"
              f" {sps:9.0f} {t10k:8.2f}s {usps:12.0f} {ut10k:5.2f}s")
    print(f"(CPP n={rows[0][2]}, everyday syllables n={rows[0][3]['all'][1]}; speed with cold per-run cache)")
    for length in (1000, 10000, 100000):
        out, extra = memory_kib(length)
        print(f"memory, {length:6d} characters: output {out:8.0f} KiB ({out * 1024 / length:4.0f} B/char),"
              f" intermediate peak {extra:6.0f} KiB ({extra * 1024 / length:4.0f} B/char)")


if __name__ == "__main__":
    main()
