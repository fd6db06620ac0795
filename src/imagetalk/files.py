"""Writing files so that nothing half-written is ever left under the user's name.

Shared by every stage that writes (like :mod:`imagetalk.types` and
:mod:`imagetalk.errors`, it imports nothing of ours). Also here: a sound track
kept in a nameless temporary file instead of memory (:class:`SampleSpool`), so
a long job's memory does not grow with its length, and :func:`return_freed_memory`.
"""

from __future__ import annotations

import contextlib
import ctypes
import gc
import json
import mmap
import os
import shutil
import tempfile
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from imagetalk.errors import ImageTalkError, OutputError

__all__ = ["atomic_path", "atomic_folder", "check_output_path", "read_json", "SampleSpool", "release_pages"]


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
        _open_permissions(temp, 0o666)
        os.replace(temp, target)
    except BaseException:
        temp.unlink(missing_ok=True)
        raise


def _open_permissions(path: Path, mode: int) -> None:
    """What a plain open() or mkdir() would have given (mkstemp and mkdtemp make private ones)."""
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(path, mode & ~umask)


@contextlib.contextmanager
def atomic_folder(path: str | os.PathLike[str]) -> Iterator[Path]:
    """A temporary folder beside ``path`` that becomes ``path`` only if the block succeeds.

    The caller has checked that ``path``, if it exists, may be replaced (see
    :func:`imagetalk.media.formats.check_video_output`): an old folder is moved
    aside, the new one renamed into place, then the old one removed. On any
    exception the temporary folder and all in it are removed; after SIGKILL it
    stays under its hidden name, and is removed by a later run after a day.

    Yields
    ------
    Path
        The folder to fill, in the same parent (so the rename is atomic).
    """
    target = Path(path)
    now = time.time()
    for stale in target.parent.glob(f".{target.name}.*.part"):
        with contextlib.suppress(OSError):
            if stale.is_dir() and now - stale.stat().st_mtime > _STALE_PART_S:
                shutil.rmtree(stale)
    try:
        temp = Path(tempfile.mkdtemp(dir=target.parent, prefix=f".{target.name}.", suffix=".part"))
    except OSError as error:
        raise OutputError(f"cannot write into {str(target.parent)!r} ({error.strerror}); choose another "
                          "output path") from None
    try:
        yield temp
        _open_permissions(temp, 0o777)
        old = None
        if target.is_dir() and any(target.iterdir()):
            old = Path(tempfile.mkdtemp(dir=target.parent, prefix=f".{target.name}.", suffix=".old"))
            os.replace(target, old)  # onto the empty folder just made
        os.replace(temp, target)  # over a missing or empty folder: one rename
    except BaseException:
        shutil.rmtree(temp, ignore_errors=True)
        raise
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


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
    except RecursionError:  # json nests no deeper than the interpreter's recursion limit (found by fuzzing)
        raise error(f"{what} {name!r} nests arrays or objects too deeply; {invalid_fix}") from None
    except ValueError as failure:  # an integer of thousands of digits (Python's int limit; found by fuzzing)
        detail = "a number has too many digits" if "digits" in str(failure) else str(failure)
        raise error(f"{what} {name!r} cannot be read ({detail}); {invalid_fix}") from None


# ----------------------------------------------------------------------------- sound tracks on disk


class SampleSpool:
    """A float32 sound track written piece by piece to a temporary file, then read back mapped from it.

    The file never has a name (``tempfile.TemporaryFile``: created unlinked), so
    nothing is left behind whatever happens to the process, SIGKILL included;
    its space is freed when the last array mapped from it is gone. Only the
    piece being appended is in memory, and the pages of the mapped track are
    read on demand (and can be given back with :func:`release_pages`), so a
    30-minute track costs about as much memory as a 1-minute one.

    Parameters
    ----------
    folder : path-like, optional
        Where the file's space is taken; the system's temporary folder by default.

    Examples
    --------
    >>> with SampleSpool() as spool:
    ...     spool.append(np.zeros(3, np.float32))
    ...     spool.append(np.ones(2, np.float32))
    ...     track = spool.samples()
    >>> track.tolist()
    [0.0, 0.0, 0.0, 1.0, 1.0]
    """

    def __init__(self, folder: str | os.PathLike[str] | None = None) -> None:
        try:
            self._file = tempfile.TemporaryFile(dir=folder)  # noqa: SIM115 - open for the spool's life
        except OSError as error:
            raise OutputError(f"cannot make a temporary file for the sound track in "
                              f"{str(folder or tempfile.gettempdir())!r} ({error.strerror}); set TMPDIR to a "
                              "writable folder") from None
        self._length = 0
        self._lock = threading.Lock()  # one thread may append while another reads what is there

    def __len__(self) -> int:
        return self._length

    def __getitem__(self, span: slice) -> np.ndarray:
        """The samples of ``span`` written so far, read from the file (a copy): for a track still growing."""
        start, stop, step = span.indices(self._length)
        if step != 1:
            raise ValueError("a spool is read in runs of samples")
        if stop <= start:
            return np.zeros(0, np.float32)
        with self._lock:
            self._file.flush()
            data = os.pread(self._file.fileno(), (stop - start) * 4, start * 4)
        return np.frombuffer(data, "<f4").astype(np.float32)

    def __enter__(self) -> SampleSpool:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()

    def append(self, samples: np.ndarray) -> None:
        """Add samples (converted to little-endian float32) at the end of the track."""
        data = np.ascontiguousarray(samples, dtype="<f4")
        with self._lock:
            try:
                self._file.write(data)
            except OSError as error:
                raise OutputError(f"cannot write the sound track to a temporary file ({error.strerror}); free "
                                  "some disk space or set TMPDIR to another folder") from None
            self._length += len(data)

    def samples(self) -> np.ndarray:
        """The whole track as a read-only (N,) float32 array mapped from the file (no copy in memory)."""
        if self._length == 0:
            return np.zeros(0, np.float32)
        with self._lock:
            self._file.flush()
        # The mapping holds its own handle on the file, so the spool may be closed and the array lives on.
        mapped = mmap.mmap(self._file.fileno(), self._length * 4, access=mmap.ACCESS_READ)
        return np.frombuffer(mapped, "<f4")

    def close(self) -> None:
        """Close the file; arrays already returned by :meth:`samples` stay valid."""
        self._file.close()


def _mapping(array: np.ndarray) -> mmap.mmap | None:
    """The memory map an array (or a view of one) was made from by :meth:`SampleSpool.samples`, if any."""
    owner: object = array
    while isinstance(owner, np.ndarray):
        owner = owner.base
    if isinstance(owner, memoryview):
        owner = owner.obj
    return owner if isinstance(owner, mmap.mmap) else None


def release_pages(array: np.ndarray, stop: int) -> None:
    """Give back the memory of ``array[:stop]`` (and of the track before it) if it is mapped from a spool.

    Pages of a file mapping that have been read stay in the process's resident
    memory until it is unmapped (or memory runs short); a reader that goes
    through a long track once calls this behind itself, so the track is never
    resident as a whole. The data is unchanged: it is read again from the file
    if touched. A no-op for arrays not made by :meth:`SampleSpool.samples` and
    where ``madvise`` is missing.
    """
    mapped = _mapping(array)
    if mapped is None or not hasattr(mmap, "MADV_DONTNEED") or stop <= 0 or array.ndim != 1 \
            or array.strides[0] <= 0:
        return
    start_address = np.frombuffer(mapped, np.uint8, count=1).ctypes.data
    end = array.ctypes.data - start_address + min(stop, len(array)) * array.strides[0]
    end -= end % mmap.PAGESIZE  # whole pages only: the page under the reader's position is still in use
    if end > 0:
        mapped.madvise(mmap.MADV_DONTNEED, 0, end)


def return_freed_memory(collect: bool = True) -> None:
    """Collect garbage, then ask glibc to give the heap's free pages back to the system (elsewhere: only the first).

    glibc keeps freed memory for the process's next allocations, so a big temporary (a LiteRT model's
    weights as they are packed on its first run, say) stays in the resident memory after it is freed;
    ``malloc_trim(0)`` returns the free pages of every arena. Takes a few milliseconds; nothing changes
    but the memory's footprint. ``collect=False`` skips the collection, which holds the interpreter lock
    (40-70 ms in the middle of a job), for a trim that frees what other threads let go of.
    """
    if collect:
        gc.collect()
    with contextlib.suppress(OSError, AttributeError):
        ctypes.CDLL("libc.so.6").malloc_trim(0)
