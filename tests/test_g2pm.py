"""The packaged polyphone model: provenance, batching, and agreement with g2pM itself."""

from __future__ import annotations

import hashlib
import re
from importlib import resources
from pathlib import Path

import pytest

from imagetalk.text import syllables, to_items
from imagetalk.text.g2pm import polyphone_model
from imagetalk.text.syllables import _analyze
from imagetalk.types import Syllable

DATA = resources.files("imagetalk.text").joinpath("data/g2pm")
FIXTURES = Path(__file__).parent / "fixtures" / "text"
CPP_SENT = Path(__file__).resolve().parents[2] / "shared" / "data" / "cpp" / "test.sent"

RUNS = ["银行在哪里", "他还没还我钱", "我们一起去看电影吧", "衣服已经干了", "长", "这条路很长他长高了",
        "他被选为班长我们为他高兴", "行"]  # fmt: skip


def test_model_file_matches_its_provenance():
    text = DATA.joinpath("PROVENANCE.md").read_text(encoding="utf-8")
    digest = re.search(r"`g2pm\.npz`: (\d+) bytes, sha256 `([0-9a-f]{64})`", text)
    assert digest, "PROVENANCE.md must give the size and sha256 of g2pm.npz"
    data = DATA.joinpath("g2pm.npz").read_bytes()
    assert len(data) == int(digest[1])
    assert hashlib.sha256(data).hexdigest() == digest[2]
    assert "Apache License" in DATA.joinpath("LICENSE-g2pM.txt").read_text(encoding="utf-8")


def test_model_shape():
    model = polyphone_model()
    assert len(model.classes) == 876 and all(c[-1].isdigit() for c in model.classes)
    assert {"行", "长", "还", "干", "为"} <= model.polyphones
    assert "ü" not in "".join(model.classes) and "u:" not in "".join(model.classes)


def _positions(run: str) -> list[int]:
    poly = polyphone_model().polyphones
    return [i for i, ch in enumerate(run) if ch in poly]


def test_batch_equals_one_run_at_a_time():
    # Padding, the reversed backward pass and the length sort must not change any answer.
    model = polyphone_model()
    positions = [_positions(r) for r in RUNS]
    together = model.predict(RUNS, positions)
    for run, pos, got in zip(RUNS, positions, together, strict=True):
        assert got == model.predict([run], [pos])[0], run
        assert len(got) == len(pos) and all(len(t) == 3 for t in got)


def test_predictions_read_the_context():
    model = polyphone_model()
    # The same character, read two ways by its context (行, 都), and a few more.
    cases = [("他在银行工作", 3, "hang2"), ("我们步行去学校", 3, "xing2"), ("他们都来了", 2, "dou1"),
             ("这是一个大都市", 5, "du1"), ("他被选为班长", 3, "wei2"), ("你在干什么", 2, "gan4")]
    answers = model.predict([r for r, _, _ in cases], [[i] for _, i, _ in cases])
    assert [a[0][0] for a in answers] == [want for _, _, want in cases]


def test_runs_without_positions_cost_nothing():
    assert polyphone_model().predict(["你好", "谢谢"], [[], []]) == [[], []]


def test_agrees_with_the_g2pm_package():
    g2pm_pkg = pytest.importorskip("g2pM")  # optional: only to check the port against the original
    if not CPP_SENT.is_file():
        pytest.skip("CPP benchmark not found")
    reference = g2pm_pkg.G2pM()
    runs = []
    for line in CPP_SENT.read_text(encoding="utf-8").splitlines()[:300]:
        runs.extend(r for r in re.findall(r"[\u4e00-\u9fff]+", line.replace("\u2581", "")) if _positions(r))
    positions = [_positions(r) for r in runs]
    ours = polyphone_model().predict(runs, positions, top=1)
    for run, pos, got in zip(runs, positions, ours, strict=True):
        theirs = reference(run, char_split=True)
        assert [g[0] for g in got] == [theirs[i].replace("u:", "v") for i in pos], run


def _polyphone_rows() -> list[tuple[str, str, str]]:
    part, rows = "dev", []
    for line in (FIXTURES / "everyday_polyphones.tsv").read_text(encoding="utf-8").splitlines():
        if line.startswith("# held-out"):
            part = "held-out"
        if line and not line.startswith("#"):
            raw, gold = line.split("\t")
            rows.append((part, raw, gold.strip()))
    return rows


def test_hybrid_helps_on_everyday_polyphones():
    """The hand-labelled everyday set: the hybrid (default) is at least as right as pypinyin
    alone on the held-out part and right on every development sentence."""
    correct = {(use, part): 0 for use in (True, False) for part in ("dev", "held-out")}
    for part, raw, gold in _polyphone_rows():
        target = raw.index("\u2581")
        for use in (True, False):
            items, _ = _analyze(raw.replace("\u2581", ""), use_g2pm=use)
            got = [it.pinyin for it, src in items if isinstance(it, Syllable) and src == target]
            correct[use, part] += bool(got) and got[0] == gold
    n_dev = sum(p == "dev" for p, _, _ in _polyphone_rows())
    assert correct[True, "dev"] == n_dev
    assert correct[True, "held-out"] >= correct[False, "held-out"]
    assert correct[True, "dev"] + correct[True, "held-out"] > correct[False, "dev"] + correct[False, "held-out"]


def test_to_items_can_turn_the_model_off():
    syllables._run_plan.cache_clear()
    on = [s.pinyin for s in to_items("衣服已經乾了") if isinstance(s, Syllable)]
    off = [s.pinyin for s in to_items("衣服已經乾了", g2pm=False) if isinstance(s, Syllable)]
    assert on[4] == "gan1" and off[4] != "gan1"
