"""The phoneme pool voice: building, checking, speaking, and its error messages (espeak builds the pools)."""

from __future__ import annotations

import logging

import numpy as np
import pytest

from imagetalk.errors import VoiceError
from imagetalk.speech import build_pool, check_pool, get_voice
from imagetalk.speech.pool import SLOT_MAX_S, SLOT_MIN_S, PoolVoice, fit_syllable
from imagetalk.types import Pause, Syllable

pytest.importorskip("espeakng_loader")


def syl(spoken: str) -> Syllable:
    return Syllable(text="字", pinyin=spoken, spoken=spoken, initial="", final="", zhuyin="")


WORDS = ["ni2", "hao3", "shi4", "jie4"]


@pytest.fixture(scope="module")
def pool(tmp_path_factory):
    folder = tmp_path_factory.mktemp("pool")
    seen = []
    report = build_pool(folder, get_voice("espeak"), syllables=WORDS, progress=lambda d, t, s: seen.append((d, t)))
    assert seen[-1] == (4, 4) and report.complete
    return folder


def test_fit_pads_and_compresses():
    sr = 16000
    short = np.ones(int(0.1 * sr), np.float32) * 0.5
    long = np.sin(np.arange(int(0.9 * sr)) * 0.3).astype(np.float32)
    assert len(fit_syllable(short, sr)) == round(SLOT_MIN_S * sr)
    assert len(fit_syllable(long, sr)) == round(SLOT_MAX_S * sr)
    assert len(fit_syllable(long, sr, rate=2.0)) == round(SLOT_MAX_S / 2 * sr)


def test_speaks_from_the_pool(pool):
    voice = get_voice(f"pool:{pool}")
    items = [syl("ni2"), syl("hao3"), Pause("，", 0.25), syl("shi4"), syl("jie4")]
    speech = voice.speak(items)
    assert speech.voice == f"pool:{pool}" and len(speech.spans_s) == 5
    for item, (a, b) in zip(items, speech.spans_s, strict=True):
        chunk = speech.audio[int(a * speech.sample_rate) : int(b * speech.sample_rate)]
        loud = float(np.sqrt(np.mean(chunk.astype(np.float64) ** 2)))
        if isinstance(item, Syllable):
            assert 0.28 <= b - a <= 0.42 and loud > 0.01
        else:
            assert loud < 1e-4


def test_toneless_file_is_the_fallback(pool, tmp_path):
    (tmp_path / "ma.wav").write_bytes((pool / "ni2.wav").read_bytes())
    speech = PoolVoice(tmp_path).speak([syl("ma3")])
    assert speech.duration_s >= SLOT_MIN_S


def test_missing_syllables_are_named_and_spoken_by_espeak(pool, caplog):
    with caplog.at_level(logging.WARNING):
        speech = get_voice(f"pool:{pool}").speak([syl("ni2"), syl("lv4")])
    assert "lv4" in caplog.text and len(speech.spans_s) == 2
    report = check_pool(pool, ["ni2", "lv4"])
    assert report.missing == ("lv4",) and "lv4" in report.summary()


def test_corrupt_wav_is_named(pool, tmp_path):
    for name in WORDS:
        (tmp_path / f"{name}.wav").write_bytes((pool / f"{name}.wav").read_bytes())
    (tmp_path / "hao3.wav").write_bytes(b"RIFF\x00\x00not a wave")
    with pytest.raises(VoiceError, match="hao3.wav"):
        PoolVoice(tmp_path).speak([syl("ni2"), syl("hao3")])
    assert [name for name, _ in check_pool(tmp_path, WORDS).corrupt] == ["hao3.wav"]


def test_no_folder_or_empty_folder(tmp_path):
    with pytest.raises(VoiceError, match="does not exist"):
        get_voice(f"pool:{tmp_path / 'nope'}")
    with pytest.raises(VoiceError, match="no .wav"):
        get_voice(f"pool:{tmp_path}")
    with pytest.raises(VoiceError, match="pool:DIR"):
        get_voice("pool:")
