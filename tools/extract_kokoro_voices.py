"""Extract the eight Mandarin Kokoro voice styles from the npm package kokoro-js 1.2.1 into the package data.

Run: ``python tools/extract_kokoro_voices.py`` (needs ``npm``). It runs ``npm pack kokoro-js@1.2.1`` in a
temporary folder, checks the tarball's sha256, and writes ``package/voices/z*.bin`` and the licence into
``src/imagetalk/data/voices/``, checking each file against ``PROVENANCE.md`` there.
"""

from __future__ import annotations

import hashlib
import re
import subprocess
import tarfile
import tempfile
from pathlib import Path

TARBALL_SHA256 = "1f0d0383ef0349af0bd9440d81dc12abbea3a5392eb645283eda876f537f5860"
OUT = Path(__file__).resolve().parents[1] / "src" / "imagetalk" / "data" / "voices"


def expected() -> dict[str, str]:
    """File name -> sha256, from the PROVENANCE table."""
    table = (OUT / "PROVENANCE.md").read_text(encoding="utf-8")
    return dict(re.findall(r"\| `([\w.-]+)` \| \d+ \| `([0-9a-f]{64})` \|", table))


def main() -> None:
    sums = expected()
    with tempfile.TemporaryDirectory() as tmp:
        subprocess.run(["npm", "pack", "--silent", "kokoro-js@1.2.1"], cwd=tmp, check=True)
        tarball = Path(tmp) / "kokoro-js-1.2.1.tgz"
        if hashlib.sha256(tarball.read_bytes()).hexdigest() != TARBALL_SHA256:
            raise SystemExit("kokoro-js-1.2.1.tgz is not the expected file (sha256 differs)")
        with tarfile.open(tarball) as tar:
            for name, sha in sums.items():
                member = "package/LICENSE" if name == "LICENSE-kokoro.txt" else f"package/voices/{name}"
                data = tar.extractfile(member).read()
                if hashlib.sha256(data).hexdigest() != sha:
                    raise SystemExit(f"{member} is not the expected file (sha256 differs)")
                (OUT / name).write_bytes(data)
                print(f"wrote {OUT / name}")


if __name__ == "__main__":
    main()
