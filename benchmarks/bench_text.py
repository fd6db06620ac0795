"""Text-stage benchmark: CPP polyphone accuracy, everyday-sentence accuracy, speed, memory.

Run: ``python benchmarks/bench_text.py [--g2pm] [--limit N]``. Prints a table.
"""

from __future__ import annotations

import argparse
import time
import tracemalloc
from pathlib import Path

from imagetalk.text.syllables import _analyze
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


def speed(use_g2pm: bool) -> tuple[float, float]:
    """(syllables per second, seconds for a 10,000-character text)."""
    lines = [ln.split("\t")[0] for ln in EVERYDAY.read_text(encoding="utf-8").splitlines() if not ln.startswith("#")]
    text = "".join(lines)
    text = (text * (10000 // len(text) + 1))[:10000]
    _analyze("暖機。", use_g2pm=use_g2pm)
    t = time.perf_counter()
    items, _ = _analyze(text, use_g2pm=use_g2pm)
    dt = time.perf_counter() - t
    n = sum(isinstance(it, Syllable) for it, _ in items)
    return n / dt, dt


def memory_kib(length: int) -> float:
    """Peak traced memory (KiB) for a text of ``length`` characters."""
    text = ("今天天氣很好，我們一起去公園散步。" * (length // 17 + 1))[:length]
    tracemalloc.start()
    _analyze(text)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return peak / 1024


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--limit", type=int, default=None, help="only the first N CPP sentences")
    args = ap.parse_args()
    rows = []
    for use in (False, True):
        name = "pypinyin+overrides" + (" +g2pM" if use else "")
        cpp, n = cpp_accuracy(use, args.limit)
        ev = everyday_accuracy(use)
        sps, t10k = speed(use)
        rows.append((name, cpp, n, ev, sps, t10k))
    print(f"{'config':26} {'CPP':>8} {'every-dev':>10} {'held-out':>9} {'all':>7} {'syl/s':>9} {'10k chars':>9}")
    for name, cpp, _n, ev, sps, t10k in rows:
        print(f"{name:26} {cpp:8.2%} {ev['dev'][0]:10.2%} {ev['held-out'][0]:9.2%} {ev['all'][0]:7.2%}"
              f" {sps:9.0f} {t10k:8.2f}s")
    print(f"(CPP n={rows[0][2]}, everyday syllables n={rows[0][3]['all'][1]})")
    for length in (1000, 10000, 50000):
        print(f"peak memory, {length:6d} characters: {memory_kib(length):8.0f} KiB")


if __name__ == "__main__":
    main()
