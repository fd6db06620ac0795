"""Startup benchmark: how long the light commands take, and how much memory, from a fresh process.

Run: ``python benchmarks/bench_startup.py [--repeat 3] [--src TREE ...] [--words [--limit N]]``. Prints a table:
wall time, CPU time (user + system: much less disturbed by other processes on a busy machine than
wall time) and peak RSS of each command (the median of ``--repeat`` runs, after one untimed run
that warms the disk cache, the ``.pyc`` files and the word index), the heavy modules it loaded,
and the ratios to ``python -c "import numpy"`` timed in the same rounds. The commands take turns
round by round, so all of them see the same machine load; the load average is printed beside the
table. ``--src`` times the same commands on other source trees (each a checkout with ``src/``) in
the same rounds, for before/after figures under one load. Issue 14's targets: ``imagetalk pinyin 你好`` <= 0.6 s and <= 150 MB, ``--help`` <= 0.35 s.

``--words`` checks that cutting words on the index of jieba's dictionary (``text/words.py``) costs
no accuracy: every sentence of the accuracy sets read both ways in this run, with the index and
with jieba itself, compared item by item (pinyin, spoken tone, word), and the accuracy figures of
``bench_text.py`` for both.
"""

from __future__ import annotations

import argparse
import logging
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
import unicodedata
from pathlib import Path

HEAVY = ("numpy", "numba", "cv2", "av", "ai_edge_litert", "jieba", "pypinyin", "opencc",
         "imagetalk.pipeline", "imagetalk.text.g2pm")  # fmt: skip
COMMANDS = [["--help"], ["--version"], ["voices"], ["pinyin", "你好"]]
TARGETS = {"--help": (0.35, None), "pinyin 你好": (0.6, 150)}  # (seconds, MB)


def cli_prefix() -> tuple[list[str], str]:
    """The command that runs ``imagetalk``: the console script beside this Python if there is
    one (what users run), else ``python -m imagetalk.cli``."""
    script = Path(sys.executable).with_name("imagetalk")
    if script.is_file() and os.access(script, os.X_OK):
        return [str(script)], str(script)
    found = shutil.which("imagetalk")
    if found and Path(found).resolve().parent == Path(sys.executable).resolve().parent:
        return [found], found
    return [sys.executable, "-m", "imagetalk.cli"], "python -m imagetalk.cli"


def run_once(cmd: list[str], env: dict[str, str] | None = None) -> tuple[float, float, int, float]:
    """(wall seconds, peak RSS in MB, exit code, CPU seconds) of one run of ``cmd``, output discarded."""
    with tempfile.TemporaryFile() as err:
        start = time.perf_counter()
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=err, stdin=subprocess.DEVNULL, env=env)
        _, status, usage = os.wait4(proc.pid, 0)  # this child's own rusage, not all children's
        wall = time.perf_counter() - start
        proc.returncode = os.waitstatus_to_exitcode(status)
    cpu = usage.ru_utime + usage.ru_stime
    return wall, usage.ru_maxrss / 1024, proc.returncode, cpu  # ru_maxrss is in KiB on Linux


def loaded_modules(args: list[str], env: dict[str, str] | None = None) -> list[str]:
    """The heavy modules that ``imagetalk ARGS`` leaves in ``sys.modules``."""
    code = ("import sys, contextlib, io\n"
            "from imagetalk.cli import main\n"
            "with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):\n"
            "    try:\n"
            f"        main({args!r})\n"
            "    except SystemExit:\n"
            "        pass\n"
            f"print(' '.join(m for m in {HEAVY!r} if m in sys.modules))")  # fmt: skip
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False, env=env)
    return out.stdout.split()


def _env(tree: str | None) -> dict[str, str] | None:
    if tree is None:
        return None
    return {**os.environ, "PYTHONPATH": str(Path(tree).resolve() / "src")}


def _pad(text: str, width: int) -> str:
    """``text`` left-aligned in ``width`` columns, counting a Chinese character as two."""
    wide = sum(unicodedata.east_asian_width(c) in "WF" for c in text)
    return text + " " * max(0, width - len(text) - wide)


def startup(repeat: int, trees: list[str] | None) -> None:
    prefix, shown = cli_prefix()
    rows: dict[str, tuple[list[str], dict[str, str] | None]] = {}
    for tree in trees or [None]:
        label = "" if tree is None else f"[{Path(tree).name}] "
        for a in COMMANDS:
            rows[label + " ".join(a)] = (prefix + a, _env(tree))
    baseline = 'python -c "import numpy"'
    rows[baseline] = ([sys.executable, "-c", "import numpy"], None)
    for cmd, env in rows.values():
        run_once(cmd, env)  # warm: disk cache, .pyc files, the word index
    load_before = os.getloadavg()
    runs: dict[str, list[tuple[float, float, int, float]]] = {name: [] for name in rows}
    for _ in range(repeat):
        for name, (cmd, env) in rows.items():
            runs[name].append(run_once(cmd, env))
    load_after = os.getloadavg()
    base_s = statistics.median(r[0] for r in runs[baseline])
    base_mb = statistics.median(r[1] for r in runs[baseline])
    base_cpu = statistics.median(r[3] for r in runs[baseline])
    print(f"imagetalk = {shown}; {os.cpu_count()} CPUs; load average {load_before[0]:.2f} before, "
          f"{load_after[0]:.2f} after; median of {repeat}")
    width = max(len(name) for name in rows) + 2
    print(f"{_pad('command', width)} {'wall':>7} {'CPU':>6} {'peak RSS':>9} {'x numpy':>8} {'x CPU':>6} {'x RSS':>6} "
          f"{'exit':>4} {'target':>14}  heavy modules loaded")
    for name, results in runs.items():
        wall = statistics.median(r[0] for r in results)
        rss = statistics.median(r[1] for r in results)
        cpu = statistics.median(r[3] for r in results)
        codes = {r[2] for r in results}
        target = TARGETS.get(name.split("] ")[-1])
        goal = "" if target is None else f"<={target[0]} s" + (f", {target[1]} MB" if target[1] else "")
        cmd, env = rows[name]
        heavy = "" if name == baseline else " ".join(loaded_modules(cmd[len(prefix):], env))
        print(f"{_pad(name, width)} {wall:6.2f}s {cpu:5.2f}s {rss:6.0f} MB {wall / base_s:8.2f} {cpu / base_cpu:6.2f}"
              f" {rss / base_mb:6.2f} "
              f"{'/'.join(map(str, sorted(codes))):>4} {goal:>14}  {heavy}")


def words_check(limit: int | None) -> None:
    """Both ways of cutting words in one run: per-sentence agreement and bench_text's accuracies."""
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import bench_text

    from imagetalk.text import polyphone, syllables, words
    from imagetalk.types import Syllable

    assert not words._jieba_loaded(), "jieba must not be loaded yet"
    logging.getLogger("imagetalk.text").setLevel(logging.ERROR)  # CPP's two unknown characters, once a pass
    sentences = []
    for path in (bench_text.EVERYDAY, bench_text.POLYPHONES):
        sentences += [ln.split("\t")[0].replace("\u2581", "") for ln in path.read_text(encoding="utf-8").splitlines()
                      if not ln.startswith("#")]  # fmt: skip
    cpp = bench_text.CPP_DIR / "test.sent"
    if cpp.is_file():
        sentences += [s.replace("\u2581", "") for s in cpp.read_text(encoding="utf-8").splitlines()[:limit]]

    def read_all() -> tuple[list, dict]:
        syllables._run_plan.cache_clear()
        polyphone._ANSWERS.clear()
        t = time.perf_counter()
        got = [[(it.text, it.pinyin, it.spoken, it.word) if isinstance(it, Syllable) else (it.text, it.seconds)
                for it in syllables.to_items(s, g2pm=use)] for use in (True, False) for s in sentences]
        dt = time.perf_counter() - t
        syllables._run_plan.cache_clear()
        acc = {use: (bench_text.cpp_accuracy(use, limit) if cpp.is_file() else (float("nan"), 0),
                     bench_text.everyday_accuracy(use), bench_text.everyday_polyphone_accuracy(use))
               for use in (True, False)}  # fmt: skip
        return got, {"acc": acc, "seconds": dt}

    words.INDEX_BUDGET_CHARS = 10**12  # the index for everything, however long
    by_index, index_info = read_all()
    assert not words._jieba_loaded(), "the index run loaded jieba"
    words._jieba()  # from here on jieba cuts
    by_jieba, jieba_info = read_all()
    differ = sum(a != b for a, b in zip(by_index, by_jieba, strict=True))
    print(f"\nwords: {len(sentences)} sentences x 2 polyphone configurations read with the index and with jieba "
          f"in this run; {differ} of {len(by_index)} differ in any item (text, pinyin, spoken, word, pause)")
    print(f"{'words by':10} {'g2pM':5} {'CPP':>7} {'spoken dev':>10} {'held-out':>8} {'poly dev':>8} {'poly held':>9}"
          f" {'reading all':>11}")
    for name, info in (("index", index_info), ("jieba", jieba_info)):
        for use in (True, False):
            (c, _n), ev, poly = info["acc"][use]
            print(f"{name:10} {'on' if use else 'off':5} {c:7.2%} {ev['dev'][0]:10.2%} {ev['held-out'][0]:8.2%}"
                  f" {poly['dev'][0]:8.2%} {poly['held-out'][0]:9.2%} {info['seconds']:10.1f}s")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=3, help="timed runs per command (median reported)")
    ap.add_argument("--src", action="append", metavar="TREE", help="time the commands on this source tree too "
                    "(a checkout with src/); repeat for several")
    ap.add_argument("--words", action="store_true", help="also check the word index against jieba")
    ap.add_argument("--limit", type=int, default=None, help="with --words: only the first N CPP sentences")
    args = ap.parse_args()
    startup(args.repeat, args.src)
    if args.words:
        words_check(args.limit)


if __name__ == "__main__":
    main()
