"""Measure each Kokoro voice's loudness and median pitch, for the table in ``imagetalk/speech/kokoro.py``.

Run: ``python tools/kokoro_gains.py [--sentences 4]``. Each voice speaks the same everyday sentences with
its gain set to 0 dB; the integrated loudness of all of them (ITU-R BS.1770, pyloudnorm) gives the gain to
-16 LUFS, and the median pitch comes from ``tests/voice_metrics.py``. Prints one table line per voice.
Needs ``pip install pyloudnorm`` (in the test extra).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import numpy as np
import pyloudnorm

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from voice_metrics import median_pitch_hz  # noqa: E402

from imagetalk.speech.kokoro import KOKORO_VOICES, KokoroVoice  # noqa: E402
from imagetalk.text.syllables import to_items  # noqa: E402

TARGET_LUFS = -16.0
#: Everyday sentences, also spoken by benchmarks/bench_voices.py.
SENTENCES = ("今天天氣很好，我們一起去公園散步吧。", "請問火車站怎麼走？", "這家餐廳的牛肉麵非常好吃。",
             "明天早上八點半，我要去銀行辦事。", "你覺得這本書怎麼樣？", "他每天騎腳踏車上班。",
             "我們下個月要去日本旅行。", "謝謝你的幫忙，我真的很感激。")


def measure(name: str, sentences: tuple[str, ...]) -> tuple[float, float]:
    voice = KokoroVoice(name)
    voice.info = dataclasses.replace(voice.info, gain_db=0.0)
    audio = np.concatenate([voice.speak(to_items(text)).audio for text in sentences])
    loudness = pyloudnorm.Meter(voice.sample_rate).integrated_loudness(audio.astype(np.float64))
    return TARGET_LUFS - loudness, median_pitch_hz(audio, voice.sample_rate)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sentences", type=int, default=4, help="how many of the sentences (default 4)")
    args = parser.parse_args()
    for info in KOKORO_VOICES:
        gain, pitch = measure(info.name, SENTENCES[: args.sentences])
        print(f"{info.name:<12} gain {gain:+.1f} dB  median pitch {pitch:.0f} Hz", flush=True)


if __name__ == "__main__":
    main()
