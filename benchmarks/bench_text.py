"""Text-stage benchmark: CPP polyphone accuracy, everyday-sentence accuracy, speed, memory.

Run: ``python benchmarks/bench_text.py [--limit N] [--repeat K]``. Prints a table comparing the
default (the g2pM hybrid) with pypinyin alone.
"""

from __future__ import annotations

import argparse
import statistics
import time
import tracemalloc
from pathlib import Path

from imagetalk.text import polyphone
from imagetalk.text.syllables import _analyze, _run_plan, _simplified, to_items
from imagetalk.types import Syllable

ROOT = Path(__file__).resolve().parents[1]
CPP_DIR = Path("/work/shared/data/cpp")
EVERYDAY = ROOT / "tests" / "fixtures" / "text" / "everyday.tsv"
POLYPHONES = ROOT / "tests" / "fixtures" / "text" / "everyday_polyphones.tsv"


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


def everyday_polyphone_accuracy(use_g2pm: bool) -> dict[str, tuple[float, int]]:
    """Share of everyday sentences whose marked polyphone gets the hand label: dev, held-out."""
    counts = {"dev": [0, 0], "held-out": [0, 0]}
    part = "dev"
    for line in POLYPHONES.read_text(encoding="utf-8").splitlines():
        if line.startswith("#"):
            part = "held-out" if line.startswith("# held-out") else part
            continue
        raw, gold = line.split("\t")
        target = raw.index("\u2581")
        items, _ = _analyze(raw.replace("\u2581", ""), use_g2pm=use_g2pm)
        got = [it.pinyin for it, src in items if isinstance(it, Syllable) and src == target]
        counts[part][0] += bool(got) and got[0] == gold.strip()
        counts[part][1] += 1
    return {k: (c[0] / c[1], c[1]) for k, c in counts.items()}


def _timed(text: str, use_g2pm: bool) -> tuple[float, float]:
    # Cold: only repetitions inside the text itself hit the caches.
    _run_plan.cache_clear()
    _simplified.cache_clear()
    polyphone._ANSWERS.clear()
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
    ap.add_argument("--repeat", type=int, default=3, help="speed runs per configuration (median reported)")
    args = ap.parse_args()
    configs = {False: "pypinyin+overrides+rules", True: "+ g2pM hybrid (default)"}
    acc = {use: (cpp_accuracy(use, args.limit), everyday_accuracy(use), everyday_polyphone_accuracy(use))
           for use in configs}  # fmt: skip
    # Speed: the configurations alternate, so both see the same machine load; the ratio
    # to the pypinyin-only baseline of the same run is what to compare between machines.
    runs: dict[bool, list[tuple[float, float, float, float]]] = {use: [] for use in configs}
    for _ in range(args.repeat):
        for use in configs:
            runs[use].append((*speed(use), *speed_unique(use)))
    med = {use: [statistics.median(r[k] for r in runs[use]) for k in range(4)] for use in configs}
    print(f"{'config':26} {'CPP':>7} {'spoken dev':>10} {'held-out':>8} {'poly dev':>8} {'poly held':>9}"
          f" {'syl/s':>7} {'10k':>6} {'unique syl/s':>12} {'10k':>6} {'ratio':>6}")
    for use, name in configs.items():
        (cpp, _n), ev, poly = acc[use]
        sps, t10k, usps, ut10k = med[use]
        print(f"{name:26} {cpp:7.2%} {ev['dev'][0]:10.2%} {ev['held-out'][0]:8.2%} {poly['dev'][0]:8.2%}"
              f" {poly['held-out'][0]:9.2%} {sps:7.0f} {t10k:5.2f}s {usps:12.0f} {ut10k:5.2f}s"
              f" {usps / med[False][2]:6.2f}")
    (_, n), ev, poly = acc[False]
    print(f"(CPP n={n}; everyday spoken syllables dev/held-out n={ev['dev'][1]}/{ev['held-out'][1]}; "
          f"everyday polyphones dev/held-out n={poly['dev'][1]}/{poly['held-out'][1]}; speed: median of "
          f"{args.repeat}, cold caches; ratio = unique-prose speed / the baseline's in this run)")
    for length in (1000, 10000, 100000):
        out, extra = memory_kib(length)
        print(f"memory, {length:6d} characters: output {out:8.0f} KiB ({out * 1024 / length:4.0f} B/char),"
              f" intermediate peak {extra:6.0f} KiB ({extra * 1024 / length:4.0f} B/char)")


if __name__ == "__main__":
    main()
