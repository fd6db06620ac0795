"""Real-synthesis tests of the espeak-ng Mandarin voice and its syllable spans."""

from __future__ import annotations

import numpy as np
import pytest

from imagetalk.errors import SettingsError, TextInputError, VoiceError
from imagetalk.types import Pause, Speech, Syllable

espeak = pytest.importorskip("imagetalk.speech.espeak")
EspeakVoice = espeak.EspeakVoice


def syl(spoken: str, text: str = "字") -> Syllable:
    """A syllable whose dictionary and spoken readings are both ``spoken``."""
    return Syllable(text=text, pinyin=spoken, spoken=spoken, initial="", final="", zhuyin="")


NI = Syllable(text="你", pinyin="ni3", spoken="ni2", initial="n", final="i", zhuyin="ㄋㄧˇ")
HAO = Syllable(text="好", pinyin="hao3", spoken="hao3", initial="h", final="ao", zhuyin="ㄏㄠˇ")

# 60 everyday syllables with mixed initials, finals and all five tones
_SIXTY_TEXT = (
    "jin1 tian1 tian1 qi4 hen3 hao3 wo3 men5 yi4 qi3 qu4 gong1 yuan2 san4 bu4 ba5 "
    "ni3 jue2 de5 zen3 me5 yang4 zhe4 shi4 yi2 ge4 ce4 shi4 ta1 shuo1 ming2 tian1 "
    "hui4 xia4 yu3 suo3 yi3 yao4 dai4 san3 lv4 se4 de5 shu4 ye4 zai4 feng1 zhong1 "
    "piao1 dong4 er2 zi5 xue2 xi2 zhong1 wen2 chang2 cheng2 ren2 min2"
)
SIXTY = _SIXTY_TEXT.split()


@pytest.fixture(scope="module")
def voice() -> EspeakVoice:
    return EspeakVoice()


def rms(speech: Speech, span: tuple[float, float]) -> float:
    a, b = (int(round(t * speech.sample_rate)) for t in span)
    chunk = speech.audio[a:b].astype(np.float64)
    return float(np.sqrt(np.mean(chunk**2))) if len(chunk) else 0.0


def check_spans(speech: Speech) -> None:
    """Spans are one per item, non-decreasing, and inside the audio."""
    assert len(speech.spans_s) == len(speech.items)
    flat = [t for span in speech.spans_s for t in span]
    assert all(a <= b + 1e-12 for a, b in zip(flat, flat[1:], strict=False))
    assert flat[0] >= 0.0
    assert flat[-1] <= speech.duration_s + 1e-9


def test_attributes(voice: EspeakVoice) -> None:
    assert voice.name == "espeak"
    assert voice.sample_rate == 22050
    assert "GPL-3.0" in voice.licence


def test_two_syllables(voice: EspeakVoice) -> None:
    speech = voice.speak([NI, HAO])
    assert isinstance(speech, Speech)
    assert speech.audio.dtype == np.float32 and speech.audio.ndim == 1
    assert np.abs(speech.audio).max() <= 1.0
    assert speech.sample_rate == voice.sample_rate
    assert speech.voice == "espeak"
    assert speech.items == (NI, HAO)
    assert 0.3 <= speech.duration_s <= 1.5
    check_spans(speech)
    # the leading silence is trimmed: the first syllable starts at once
    assert speech.spans_s[0][0] == 0.0
    # the last syllable ends where the voice stops, with a short tail only
    assert speech.spans_s[-1][1] == pytest.approx(speech.duration_s)
    # syllables are contiguous within a clause
    assert speech.spans_s[0][1] == speech.spans_s[1][0]


def test_syllable_spans_hold_energy(voice: EspeakVoice) -> None:
    speech = voice.speak([syl(s) for s in ["ma1", "ma2", "ma3", "ma4", "ma5"]])
    check_spans(speech)
    loud = max(rms(speech, s) for s in speech.spans_s)
    for span in speech.spans_s:
        assert span[1] - span[0] > 0.05
        assert rms(speech, span) > 0.2 * loud


def test_pauses_are_silent_and_timed(voice: EspeakVoice) -> None:
    items = [NI, HAO, Pause("，", 0.3), syl("ma1"), Pause("。", 0.5)]
    speech = voice.speak(items)
    check_spans(speech)
    for item, (a, b) in zip(items, speech.spans_s, strict=True):
        if isinstance(item, Pause):
            assert b - a == pytest.approx(item.seconds, abs=1 / speech.sample_rate)
            assert rms(speech, (a, b)) < 1e-4
        else:
            assert rms(speech, (a, b)) > 0.01
    # the audio ends with the final pause
    assert speech.spans_s[-1][1] == pytest.approx(speech.duration_s)


def test_leading_pause(voice: EspeakVoice) -> None:
    speech = voice.speak([Pause("\n", 0.2), syl("ma1")])
    check_spans(speech)
    assert speech.spans_s[0] == pytest.approx((0.0, 0.2), abs=1e-4)
    assert speech.spans_s[1][0] == pytest.approx(0.2, abs=1e-4)


def test_pause_scales_with_rate(voice: EspeakVoice) -> None:
    speech = voice.speak([syl("ma1"), Pause("，", 0.4)], rate=2.0)
    a, b = speech.spans_s[1]
    assert b - a == pytest.approx(0.2, abs=1e-3)


@pytest.mark.parametrize("spoken", ["xiong2", "jiong3", "qiong2"])
def test_iong_syllables_missing_from_dictionary(voice: EspeakVoice, spoken: str) -> None:
    speech = voice.speak([syl("wo3"), syl(spoken), syl("ma1")])
    check_spans(speech)
    a, b = speech.spans_s[1]
    assert b - a > 0.1  # its own event, not merged into a neighbour
    assert rms(speech, (a, b)) > 0.02


def test_ü_spellings(voice: EspeakVoice) -> None:
    speech = voice.speak([syl("lv4"), syl("nü3"), syl("er2")])
    check_spans(speech)
    assert all(b - a > 0.05 for a, b in speech.spans_s)


def test_sixty_syllable_clause_keeps_all_events(voice: EspeakVoice, caplog) -> None:
    speech = voice.speak([syl(s) for s in SIXTY])
    check_spans(speech)
    assert "split proportionally" not in caplog.text
    lengths = [b - a for a, b in speech.spans_s]
    assert min(lengths) > 0.05 and max(lengths) < 1.0
    assert 8.0 < speech.duration_s < 30.0


def test_very_long_clause_is_spoken_completely(voice: EspeakVoice, caplog) -> None:
    # one espeak call drops everything after ~135 syllables; the voice must split
    items = [syl(s) for s in SIXTY * 3]
    speech = voice.speak(items)
    check_spans(speech)
    assert "split proportionally" not in caplog.text
    lengths = np.diff([a for a, _ in speech.spans_s] + [speech.duration_s])
    assert lengths.min() > 0.05
    # the end of the audio is still speech, not a lost tail
    assert rms(speech, speech.spans_s[-1]) > 0.01


def test_faster_rate_is_shorter(voice: EspeakVoice) -> None:
    items = [syl(s) for s in SIXTY[:20]]
    normal = voice.speak(items, rate=1.0).duration_s
    fast = voice.speak(items, rate=2.0).duration_s
    slow = voice.speak(items, rate=0.5).duration_s
    assert fast < normal < slow
    assert 0.4 < fast / normal < 0.6  # rate 2.0 is about twice as fast


@pytest.mark.parametrize("rate", [0.49, 2.01, 0.0, -1.0, float("nan"), float("inf")])
def test_bad_rate(voice: EspeakVoice, rate: float) -> None:
    with pytest.raises(SettingsError):
        voice.speak([NI], rate=rate)


@pytest.mark.parametrize("items", [[], [Pause("。", 0.5)]])
def test_nothing_to_say(voice: EspeakVoice, items: list) -> None:
    with pytest.raises(TextInputError):
        voice.speak(items)


@pytest.mark.parametrize("spoken", ["ma", "ma6", "[[a]] ma1", "ni3 hao3", "", "你1"])
def test_bad_spoken_reading(voice: EspeakVoice, spoken: str) -> None:
    with pytest.raises(TextInputError):
        voice.speak([syl(spoken)])


def test_unknown_voice() -> None:
    with pytest.raises(VoiceError):
        EspeakVoice(voice="no-such-voice-xyz")


def test_is_thread_safe(voice: EspeakVoice) -> None:
    from concurrent.futures import ThreadPoolExecutor

    items = [syl(s) for s in SIXTY[:10]]
    expected = voice.speak(items)
    with ThreadPoolExecutor(4) as pool:
        results = list(pool.map(lambda _: voice.speak(items), range(8)))
    # espeak is not bit-exact from call to call (about +-5 ms), so compare loosely;
    # a broken lock would mix two utterances' audio and events instead.
    for r in results:
        check_spans(r)
        assert r.duration_s == pytest.approx(expected.duration_s, abs=0.05)
        starts = np.array([a for a, _ in r.spans_s])
        assert np.abs(starts - [a for a, _ in expected.spans_s]).max() < 0.05


def test_library_load_failure_is_a_voice_error(monkeypatch, tmp_path) -> None:
    import espeakng_loader

    monkeypatch.setattr(espeakng_loader, "get_library_path", lambda: str(tmp_path / "missing.so"))
    with pytest.raises(VoiceError) as info:
        espeak._Engine()  # a fresh engine, not the process-wide one
    message = str(info.value)
    assert "\n" not in message and "pip install" in message
