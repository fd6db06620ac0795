"""The live window's ``/voices`` and ``/voice NAME``, run headless (SDL's dummy drivers): only espeak speaks."""

from __future__ import annotations

import os

os.environ["SDL_VIDEODRIVER"] = "dummy"
os.environ["SDL_AUDIODRIVER"] = "dummy"
os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")

from importlib import resources  # noqa: E402

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from imagetalk import pipeline  # noqa: E402
from imagetalk.animate.life import LifeSettings  # noqa: E402
from imagetalk.types import Syllable  # noqa: E402

pygame = pytest.importorskip("pygame")
live = pytest.importorskip("imagetalk.live.player")

STILL = pipeline.Settings(voice="neural", life=LifeSettings(blink=False, head=0.0, jitter_px=0.0))


@pytest.fixture(scope="module")
def face_path():
    with resources.as_file(resources.files("imagetalk").joinpath("data", "faces", "demo_face.png")) as path:
        yield str(path)


def _top_brightness(player) -> float:
    return float(pygame.surfarray.array3d(player.window.screen)[:, :40].mean())


def test_voices_lists_the_groups_and_voice_switches_and_says_the_sample(face_path, capsys):
    with live.LivePlayer([face_path], STILL, headless=True, clock=lambda: 100.0, threaded=False, warm=False,
                         audio=False) as player:
        player.step()
        bare = _top_brightness(player)
        player.post_text("/voices")
        player.post_key("return")
        player.step()
        lines = player.window.message.split("\n")
        assert lines[0].startswith("voices")
        titles = [line for line in lines[1:] if not line.startswith("  ")]
        assert titles == ["women:", "men:", "children:", "other: not neural, or recorded syllables:"]
        block = "\n".join(lines)
        assert "women:\n  neural: woman, not for commercial use\n  zf_xiaobei: woman, commercial use ok" in block
        men = block.split("men:\n")[2].split("children:")[0]
        assert "zm_yunjian: man, commercial use ok" in men and "zf_" not in men and "zm_yunxia" not in men
        assert block.split("children:\n")[1].split("other")[0] == "  zm_yunxia: boy, commercial use ok\n"
        assert block.endswith("  espeak: woman, commercial use ok\n  pool:DIR: not for commercial use")
        assert _top_brightness(player) < bare - 10, "the list is drawn over the face"
        assert "zm_yunjian: man, commercial use ok" in capsys.readouterr().err, "and printed in the terminal"
        assert not player.schedule.playing and player.stats().utterances == 0, "a command is not spoken"

        player.say("/voice espeak")
        player.step()
        assert player.voice == "espeak" and player.window.message == "voice: espeak"
        pieces = list(player.schedule.playing)  # clause by clause
        assert pieces and all(piece.speech.voice == "espeak" for piece in pieces)
        said = "".join(item.text for piece in pieces for item in piece.speech.items if isinstance(item, Syllable))
        assert said == "你好我是机器合成的声音", "the sample line names the voice's kind"
        assert max(np.abs(piece.speech.audio).max() for piece in pieces) > 0.05
        player.say("你好")  # what is typed next speaks in the new voice too
        player.step()
        later = [*player.schedule.playing, *player.schedule.pending]
        assert len(later) == len(pieces) + 1 and later[-1].speech.voice == "espeak"

        for line in ("/voice robot", "/voice"):
            player.say(line)
            player.step()
        unknown, bare_command = player.stats().messages[-2:]
        assert unknown.startswith("unknown voice 'robot'") and "\n" not in unknown
        assert bare_command.startswith("/voice needs a name")
        assert player.voice == "espeak"
        assert len([*player.schedule.playing, *player.schedule.pending]) == len(later), "a bad command says nothing"


def test_play_voice_still_chooses_the_voice(face_path):
    with live.LivePlayer([face_path], STILL, "espeak", headless=True, clock=lambda: 100.0, threaded=False,
                         warm=False, audio=False) as player:
        player.say("你好")
        player.step()
        assert player.voice == "espeak" and player.schedule.playing[0].speech.voice == "espeak"
