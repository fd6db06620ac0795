"""Linear (the paper's) versus eased interpolation between mouth key frames, measured.

    python benchmarks/bench_animation.py

Two proxies for "looks better", on a few sentences spoken by the espeak voice:

* sync: correlation between the mouth opening (inner-lip gap of the pose)
  and the loudness envelope of the audio. Higher means the mouth opens when
  the sound is loud.
* smoothness: the mean absolute jerk of the opening (third difference at
  100 Hz). Lower means fewer sudden changes of speed at key frames.
"""

from __future__ import annotations

import numpy as np

import imagetalk
from imagetalk.face.mask import load_talk_mask
from imagetalk.pipeline import Settings, animate, pad_speech, speak, video_of

SENTENCES = [
    "你好，我是孫中山。歡迎來到台灣。",
    "今天天氣很好，我們一起去公園散步吧。",
    "爸爸買麵包，媽媽不怕。",
    "這個問題很有意思，我想了很久。",
]


def measure(face, sentence: str, ease: bool) -> tuple[float, float]:
    mask = load_talk_mask()
    upper, lower = mask.groups["inner_lip_upper"], mask.groups["inner_lip_lower"]
    middle = len(upper) // 2
    speech = pad_speech(speak(sentence, "espeak"))
    settings = Settings(ease=ease, life=imagetalk.pipeline.LifeSettings(blink=False, head=0, jitter_px=0))
    video = video_of(face, speech, animate(speech, settings), settings)
    times = np.arange(0, speech.duration_s, 0.01)
    opening = np.array([np.linalg.norm(np.diff(video.pose_at(t)[[upper[middle], lower[middle]]], axis=0))
                        for t in times])
    hop = speech.sample_rate // 100
    count = min(len(times), len(speech.audio) // hop)
    audio = speech.audio[: count * hop].reshape(count, hop)
    loudness = np.sqrt((audio.astype(np.float64) ** 2).mean(axis=1))
    loudness = np.convolve(loudness, np.ones(5) / 5, mode="same")
    sync = float(np.corrcoef(opening[: len(loudness)], loudness)[0, 1])
    jerk = float(np.abs(np.diff(opening, 3)).mean())
    return sync, jerk


def main() -> None:
    from skimage import data

    face = imagetalk.fit_face(data.astronaut())
    rows = {False: [], True: []}
    for sentence in SENTENCES:
        for ease in (False, True):
            rows[ease].append(measure(face, sentence, ease))
    linear, eased = np.array(rows[False]), np.array(rows[True])
    print("| interpolation | sync (corr. with loudness) | jerk (px per step^3) | jerk ratio |")
    print("|---|---|---|---|")
    print(f"| linear (paper) | {linear[:, 0].mean():.3f} | {linear[:, 1].mean():.4f} | 1.00 |")
    print(f"| ease (smoothstep) | {eased[:, 0].mean():.3f} | {eased[:, 1].mean():.4f} | "
          f"{eased[:, 1].mean() / linear[:, 1].mean():.2f} |")


if __name__ == "__main__":
    main()
