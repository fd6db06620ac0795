"""Convert the g2pM polyphone model into the package's plain-array file.

g2pM (https://github.com/kakaobrain/g2pM, Apache-2.0) ships its BiLSTM weights and
vocabularies as Python pickles. Image Talk runs the same network with its own batched
inference (``imagetalk.text.g2pm``), so it needs only the arrays: this script reads
the installed g2pM package and writes ``src/imagetalk/text/data/g2pm/g2pm.npz``
(loadable with ``allow_pickle=False``) plus its licence and provenance.

Run: ``pip install g2pM==0.1.2.5 && python tools/convert_g2pm.py``.
"""

from __future__ import annotations

import hashlib
import importlib.metadata
import pickle
import shutil
from pathlib import Path

import numpy as np

OUT = Path(__file__).resolve().parents[1] / "src" / "imagetalk" / "text" / "data" / "g2pm"
WEIGHTS = (
    "embedding.weight",
    "lstm.weight_ih_l0", "lstm.weight_hh_l0", "lstm.bias_ih_l0", "lstm.bias_hh_l0",
    "lstm.weight_ih_l0_reverse", "lstm.weight_hh_l0_reverse", "lstm.bias_ih_l0_reverse", "lstm.bias_hh_l0_reverse",
    "logit_layer.0.weight", "logit_layer.0.bias", "logit_layer.2.weight", "logit_layer.2.bias",
)  # fmt: skip


def _load(pkg: Path, name: str):
    with open(pkg / name, "rb") as f:
        return pickle.load(f)  # noqa: S301 - the installed g2pM package's own files


def main() -> None:
    import g2pM

    pkg = Path(g2pM.__file__).parent
    version = importlib.metadata.version("g2pM")
    state = _load(pkg, "np_ckpt.pkl")
    char2idx: dict[str, int] = _load(pkg, "char2idx.pkl")
    class2idx: dict[str, int] = _load(pkg, "class2idx.pkl")
    cedict: dict[str, list[str]] = _load(pkg, "digest_cedict.pkl")

    tokens = [""] * len(char2idx)
    for token, idx in char2idx.items():
        tokens[idx] = token
    classes = [""] * len(class2idx)
    for pron, idx in class2idx.items():
        classes[idx] = pron
    polyphones = sorted(ch for ch, prons in cedict.items() if len(ch) == 1 and len(prons) > 1)

    arrays = {name.replace(".", "_"): np.asarray(state[name], dtype=np.float32) for name in WEIGHTS}
    arrays["tokens"] = np.array(tokens)
    arrays["classes"] = np.array(classes)
    arrays["polyphones"] = np.array(polyphones)
    OUT.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(OUT / "g2pm.npz", **arrays)

    dist = Path(importlib.metadata.distribution("g2pM")._path)  # type: ignore[attr-defined]
    shutil.copyfile(dist / "LICENSE", OUT / "LICENSE-g2pM.txt")
    rows = []
    for name in ("np_ckpt.pkl", "char2idx.pkl", "class2idx.pkl", "digest_cedict.pkl"):
        data = (pkg / name).read_bytes()
        rows.append(f"| `g2pM/{name}` | {len(data)} | `{hashlib.sha256(data).hexdigest()}` |")
    npz = (OUT / "g2pm.npz").read_bytes()
    (OUT / "PROVENANCE.md").write_text(
        "# Provenance of the polyphone model\n\n"
        f"`g2pm.npz` is converted by `tools/convert_g2pm.py` from g2pM {version} on PyPI\n"
        "([kakaobrain/g2pM](https://github.com/kakaobrain/g2pM); Park and Lee, *g2pM: A Neural\n"
        "Grapheme-to-Phoneme Conversion Package for Mandarin Chinese Based on a New Open Benchmark\n"
        "Dataset*, Interspeech 2020). The network (a one-layer bidirectional LSTM, 64-wide character\n"
        "embeddings, 32 hidden units each way, two dense layers over 876 pinyin classes) was trained\n"
        "by its authors on the CPP training split. The weights are unchanged, stored as float32\n"
        "arrays with the token and class lists and the list of characters g2pM's dictionary gives\n"
        "more than one reading (`polyphones`).\n\n"
        "| source file | bytes | sha256 |\n| --- | ---: | --- |\n" + "\n".join(rows) + "\n\n"
        f"`g2pm.npz`: {len(npz)} bytes, sha256 `{hashlib.sha256(npz).hexdigest()}`.\n\n"
        "## Licence\n\nApache License 2.0, the licence of g2pM; its text is in `LICENSE-g2pM.txt`\n"
        "(copied from the g2pM distribution's `LICENSE`).\n",
        encoding="utf-8",
    )
    print(f"wrote {OUT / 'g2pm.npz'} ({len(npz)} bytes, {len(tokens)} tokens, {len(classes)} classes, "
          f"{len(polyphones)} polyphones)")


if __name__ == "__main__":
    main()
