"""Writing files so that nothing half-written is ever left under the user's name.

Shared by every stage that writes (like :mod:`imagetalk.types` and
:mod:`imagetalk.errors`, it imports nothing of ours).
"""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from imagetalk.errors import ImageTalkError, OutputError

__all__ = ["atomic_path", "check_output_path", "read_json"]


#: A temporary file this old was left by a killed process (SIGKILL cannot be caught): it is removed.
_STALE_PART_S = 24 * 3600


def _sweep_stale_parts(target: Path) -> None:
    now = time.time()
    for stale in target.parent.glob(f".{target.stem}.*.part{target.suffix}"):
        with contextlib.suppress(OSError):
            if now - stale.stat().st_mtime > _STALE_PART_S:
                stale.unlink()


def check_output_path(path: str | os.PathLike[str]) -> None:
    """Refuse, before any work, an output path that cannot be a file: a folder, or under a missing folder or a file.

    Raises
    ------
    OutputError
        Naming the path and what to do instead.
    """
    target = Path(path)
    if target.is_dir():
        raise OutputError(f"the output {str(target)!r} is a folder; give a file name such as {target}/out.mp4")
    if target.parent.exists() and not target.parent.is_dir():
        raise OutputError(f"cannot write {str(target)!r}: {str(target.parent)!r} is a file, not a folder; choose "
                          "another path")
    if not target.parent.is_dir():
        raise OutputError(f"cannot write {str(target)!r}: the folder {str(target.parent)!r} does not exist; "
                          "create it or choose another path")


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str]) -> Iterator[Path]:
    """A temporary path beside ``path`` that becomes ``path`` only if the block succeeds.

    On any exception, Ctrl-C included, the temporary file is removed and the
    target is left as it was.

    Parameters
    ----------
    path : path-like
        The file to write.

    Yields
    ------
    Path
        Where to write, in the same folder (so the final rename is atomic) and
        with the same suffix (so writers that infer a format from it still work).

    Raises
    ------
    OutputError
        If the folder does not exist or cannot be written to.
    """
    target = Path(path)
    check_output_path(target)
    _sweep_stale_parts(target)
    try:
        handle, name = tempfile.mkstemp(dir=target.parent, prefix=f".{target.stem}.", suffix=f".part{target.suffix}")
        os.close(handle)
    except OSError as error:
        raise OutputError(f"cannot write into {str(target.parent)!r} ({error.strerror}); choose another "
                          "output path") from None
    temp = Path(name)
    try:
        yield temp
        # mkstemp makes the file private (0600); give it the permissions a plain open() would.
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(temp, 0o666 & ~umask)
        os.replace(temp, target)
    except BaseException:
        temp.unlink(missing_ok=True)
        raise


def read_json(path: str | os.PathLike[str], error: type[ImageTalkError], what: str, missing_fix: str,
              invalid_fix: str) -> Any:
    """Parse a JSON file, or raise ``error`` with a one-line message naming the file and the fix.

    Parameters
    ----------
    path : path-like
        The file.
    error : ImageTalkError subclass
        What to raise.
    what : str
        What the file is, for the message: ``"mask file"``, ``"timeline"`` ...
    missing_fix, invalid_fix : str
        What to do if the file is missing, or is not readable JSON.
    """
    name = str(path)
    try:
        return json.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise error(f"{what} {name!r} does not exist; {missing_fix}") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as failure:
        raise error(f"{what} {name!r} is not valid JSON ({failure}); {invalid_fix}") from None
