"""Benchmark the voices: load time, real-time factor, time to first audio, timing accuracy, memory.

Run: ``python benchmarks/bench_voices.py [--voices neural,espeak] [--long 2000]``. Prints a table.

Time to first audio: until ``speak_clauses`` yields its first piece for a 10-syllable sentence, the
median of 5 runs.

Timing accuracy: at every boundary between two syllables inside a clause, the
distance from the reported boundary to the deepest dip of short-time energy
(10 ms frames) within +-60 ms of it; the median over a 120-syllable text.
"""

from __future__ import annotations

import argparse
import resource
import time

import numpy as np

from imagetalk.speech import get_voice, speak_clauses
from imagetalk.types import Pause, Syllable

TEXT = ["jin1", "tian1", "tian1", "qi4", "hen3", "hao3", "wo3", "men5", "yi4", "qi3", "qu4", "gong1", "yuan2", "san4", "bu4", "ba5", "ni3", "jue2", "de5", "zen3", "me5", "yang4", "zhe4", "shi4", "yi2", "ge4", "ce4", "shi4", "ta1", "shuo1", "ming2", "tian1", "hui4", "xia4", "yu3", "suo3", "yi3", "yao4", "dai4", "san3", "lv4", "se4", "de5", "shu4", "ye4", "zai4", "feng1", "zhong1", "piao1", "dong4", "er2", "zi5", "xue2", "xi2", "zhong1", "wen2", "chang2", "cheng2", "ren2", "min2"]


def items(n: int, clause: int = 12) -> list:
    out: list = []
    for k in range(n):
        s = TEXT[k % len(TEXT)]
        out.append(Syllable(text="字", pinyin=s, spoken=s, initial="", final="", zhuyin="", word=""))
        if k % clause == clause - 1:
            out.append(Pause("，", 0.25))
    return out


def dip_errors(speech, search_s: float = 0.06) -> list[float]:
    sr = speech.sample_rate
    hop = int(0.005 * sr)
    win = int(0.010 * sr)
    audio = speech.audio.astype(np.float64)
    n = max(0, (len(audio) - win) // hop + 1)
    energy = np.array([np.mean(audio[i * hop : i * hop + win] ** 2) for i in range(n)])
    centres = (np.arange(n) * hop + win / 2) / sr
    errors = []
    for k in range(len(speech.items) - 1):
        if isinstance(speech.items[k], Syllable) and isinstance(speech.items[k + 1], Syllable):
            t = speech.spans_s[k][1]
            near = np.nonzero(np.abs(centres - t) <= search_s)[0]
            if len(near):
                errors.append(abs(centres[near[np.argmin(energy[near])]] - t))
    return errors


def bench(name: str, long_n: int) -> dict:
    t0 = time.perf_counter()
    voice = get_voice(name, fallback=False)
    load = time.perf_counter() - t0
    voice.speak(items(4))  # warm up
    ten = items(10, clause=10)[:10]
    ttfas = []
    for _ in range(5):  # the median of 5: one run is at the mercy of other jobs on a shared machine
        t0 = time.perf_counter()
        first = next(iter(speak_clauses(voice, ten)))
        ttfas.append(time.perf_counter() - t0)
    ttfa = float(np.median(ttfas))
    text = items(120)
    t0 = time.perf_counter()
    speech = voice.speak(text)
    rtf = (time.perf_counter() - t0) / speech.duration_s
    errors = dip_errors(speech)
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    t0 = time.perf_counter()
    total = 0.0
    for piece in speak_clauses(voice, items(long_n)):
        total += piece.duration_s  # a player would consume and drop each piece
    long_rtf = (time.perf_counter() - t0) / total
    rss1 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return {"voice": voice.name, "load_s": load, "first_audio_ms": 1000 * ttfa, "first_len_s": first.duration_s,
            "rtf": rtf, "dip_median_ms": 1000 * float(np.median(errors)),
            "dip_p90_ms": 1000 * float(np.percentile(errors, 90)),
            "long_rtf": long_rtf, "long_peak_rss_growth_mb": (rss1 - rss0) / 1024}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--voices", default="neural,espeak")
    parser.add_argument("--long", type=int, default=2000, help="syllables in the long-text run")
    args = parser.parse_args()
    rows = [bench(name, args.long) for name in args.voices.split(",")]
    keys = list(rows[0])
    print(" | ".join(f"{k:>14}" for k in keys))
    for row in rows:
        print(" | ".join(f"{v:>14.3f}" if isinstance(v, float) else f"{v:>14}" for v in row.values()))


if __name__ == "__main__":
    main()
