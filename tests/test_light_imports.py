"""The light paths stay light: the package and the text stage load no video, render or model stack.

Each check runs in a fresh interpreter, so that what it finds in ``sys.modules`` is what that
path loaded, not what other tests did.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

import imagetalk

SRC = Path(__file__).resolve().parents[1] / "src"
HEAVY = ["numba", "cv2", "av", "ai_edge_litert", "imagetalk.pipeline"]


def _loaded(code: str, watch: list[str]) -> list[str]:
    """The modules of ``watch`` that are in ``sys.modules`` after running ``code`` in a fresh Python."""
    probe = f"{code}\nimport json, sys\nprint(json.dumps([m for m in {watch!r} if m in sys.modules]))"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(SRC), os.environ.get("PYTHONPATH", "")])}
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, env=env, check=True)
    return json.loads(out.stdout.splitlines()[-1])


def test_import_imagetalk_loads_no_heavy_stack():
    assert _loaded("import imagetalk; imagetalk.__version__; imagetalk.ImageTalkError", HEAVY) == []


def test_short_text_needs_neither_jieba_nor_the_polyphone_model():
    # 你好 is one dictionary phrase: no word for jieba's dictionary, no polyphone for g2pM.
    code = "import imagetalk.text\nassert [s.spoken for s in imagetalk.text.to_items('你好')] == ['ni2', 'hao3']"
    assert _loaded(code, [*HEAVY, "jieba", "imagetalk.text.g2pm"]) == []


def test_a_polyphone_outside_phrases_still_asks_the_model():
    code = "import imagetalk.text\nassert imagetalk.text.to_items('衣服已經乾了')[4].pinyin == 'gan1'"
    assert _loaded(code, [*HEAVY, "jieba", "imagetalk.text.g2pm"]) == ["imagetalk.text.g2pm"]


def test_public_names_load_on_first_use():
    from imagetalk import errors, pipeline

    assert set(imagetalk.__all__) <= set(dir(imagetalk))
    for name in imagetalk.__all__:
        assert getattr(imagetalk, name) is getattr(pipeline if name != "ImageTalkError" else errors, name)
    with pytest.raises(AttributeError, match="no_such_name"):
        imagetalk.no_such_name  # noqa: B018
