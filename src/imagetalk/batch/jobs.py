"""The jobs file: one row per video, read into say arguments checked by the ``say`` command's own parser.

A row's columns are ``image``, ``text`` (or ``text_file``) and ``output``, then any option of
``imagetalk say`` under its own name (``voice``, ``size``, ``no_blink`` or ``no-blink``, ...). Each row
becomes the argument list ``imagetalk say`` would be given, and that list is parsed by the same parser
(:func:`imagetalk.say_command.add_say_arguments`), so a bad value fails its row with the very line
``say`` prints. An unknown column fails the whole file at once: a misspelt header would otherwise fail
every row, or worse, be ignored.
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import io
import json
import os
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from imagetalk import __version__
from imagetalk.errors import ImageTalkError, SettingsError
from imagetalk.say_command import RaisingParser, add_say_arguments, settings_of

__all__ = ["Job", "read_jobs", "say_parser", "parse_say", "job_key", "key_path", "JOB_COLUMNS"]

#: The columns every jobs file needs (and ``text`` or ``text_file``).
JOB_COLUMNS = ("image", "output")
#: Say options that name an input file: read relative to the jobs file, and hashed by their bytes in the key.
_INPUT_FILES = ("image", "text_file", "mask", "audio", "pool", "from_timeline")
#: Say options a row may not set: the batch chooses the output, draws no progress bar per job, and writes
#: only the video (the extra exports would need outputs of their own).
_NOT_IN_ROWS = {"output", "quiet", "timeline", "visemes", "params", "help", "transcript"}
_TRUE, _FALSE = {"1", "true", "yes", "y", "on"}, {"0", "false", "no", "n", "off", ""}


@dataclass(frozen=True)
class Job:
    """One row of the jobs file, read and checked.

    Attributes
    ----------
    row : int
        Its number in the file, from 1 (the header is not a row; in JSON Lines, the line number).
    where : str
        How messages name it: ``"jobs.csv row 3"``.
    output : str
        The video's path as the row gives it, relative to the ``--out`` folder.
    argv : tuple of str
        The arguments of ``imagetalk say`` for this row, input paths made absolute; empty if it failed.
    key : str or None
        The row's identity (:func:`job_key`); ``None`` when an input cannot be read (the job then fails with
        the message ``say`` gives).
    error : str or None
        Why the row cannot run, as one line; ``None`` for a good row.
    exit_code : int
        The exit code ``say`` would give for ``error``; 0 for a good row.
    """

    row: int
    where: str
    output: str
    argv: tuple[str, ...] = ()
    key: str | None = None
    error: str | None = None
    exit_code: int = 0


def say_parser() -> argparse.ArgumentParser:
    """The ``say`` command's parser, raising :class:`SettingsError` instead of ending the process."""
    parser = RaisingParser(prog="imagetalk say", add_help=False)
    add_say_arguments(parser)
    return parser


def parse_say(argv: tuple[str, ...] | list[str], parser: argparse.ArgumentParser | None = None) -> argparse.Namespace:
    """A row's say arguments, parsed and their settings checked as ``imagetalk say`` checks them."""
    args = (parser or say_parser()).parse_args(list(argv))
    settings_of(args)  # ranges, emotions, voice name: the say command's own checks, its own messages
    return args


def _columns(parser: argparse.ArgumentParser) -> dict[str, argparse.Action]:
    """Each column name a row may use, both ``frame_time`` and ``frame-time``, to its say option."""
    columns: dict[str, argparse.Action] = {}
    for action in parser._actions:
        if action.dest in _NOT_IN_ROWS or action.dest == "text":
            continue
        names = {action.dest} | {flag.lstrip("-") for flag in action.option_strings if flag.startswith("--")}
        for name in names:
            columns[name] = columns[name.replace("-", "_")] = action
    columns["text"] = next(action for action in parser._actions if action.dest == "transcript")
    return columns


def _decode(data: bytes, name: str) -> str:
    from imagetalk import pipeline  # UTF-8 (a BOM allowed), UTF-16, Big-5: as text files are read

    try:
        return pipeline.decode_text(data)
    except ImageTalkError as error:
        raise SettingsError(f"jobs file {name!r}: {error}") from None


def _records(path: Path) -> Iterator[tuple[int, dict[str, object]]]:
    """``(row, {column: value})`` of a CSV or JSON Lines file, rows numbered from 1."""
    try:
        data = path.read_bytes()
    except OSError as error:
        raise SettingsError(f"cannot read jobs file {str(path)!r} ({error.strerror}); check the path") from None
    text = _decode(data, str(path))
    if path.suffix.lower() in (".jsonl", ".ndjson", ".json"):
        for number, line in enumerate(text.splitlines(), 1):
            if not line.strip():
                continue
            try:
                record = json.loads(line)
            except json.JSONDecodeError as error:
                raise SettingsError(f"jobs file {str(path)!r} line {number} is not JSON ({error.msg}); write one "
                                    "JSON object per line") from None
            if not isinstance(record, dict):
                raise SettingsError(f"jobs file {str(path)!r} line {number} is not a JSON object; write one "
                                    '{"image": ..., "text": ..., "output": ...} per line')
            yield number, record
        return
    reader = csv.DictReader(io.StringIO(text, newline=""))
    if reader.fieldnames is None:
        raise SettingsError(f"jobs file {str(path)!r} is empty; give a header line: image,text,output")
    for number, record in enumerate(reader, 1):
        if None in record:  # more cells than the header has names
            raise SettingsError(f"jobs file {str(path)!r} row {number} has more cells than the header; quote "
                                "values that contain commas")
        yield number, record


def _check_columns(names: set[str], known: dict[str, argparse.Action], path: Path, where: str) -> None:
    unknown = sorted(names - set(known) - set(JOB_COLUMNS))
    if unknown:
        raise SettingsError(f"jobs file {str(path)!r}{where}: unknown column {unknown[0]!r}; use image, text or "
                            "text_file, output, and the names of 'imagetalk say' options (see 'imagetalk say --help')")
    missing = [name for name in JOB_COLUMNS if name not in names]
    if "text" not in names and "text_file" not in names and "text-file" not in names:
        missing.append("text")
    if missing:
        raise SettingsError(f"jobs file {str(path)!r}{where} has no {missing[0]!r} column; every job needs image, "
                            "text (or text_file) and output")


def _flag(action: argparse.Action, column: str, value: object) -> list[str]:
    """The say argument(s) for one cell: ``--size=128``; a switch given only when the cell says true."""
    flag = next(name for name in action.option_strings if name.startswith("--"))
    if action.nargs == 0:  # a switch: --no-blink, --ease
        word = str(value).strip().lower()
        if isinstance(value, bool) or word in _TRUE | _FALSE:
            return [flag] if value is True or word in _TRUE else []
        raise SettingsError(f"column {column!r} wants true or false, got {value!r}")
    return [f"{flag}={value}"]  # one token, so that a value starting with '-' is not taken for an option


def _inside(out_dir: Path, output: str) -> Path:
    target = (out_dir / output).resolve()
    if not output or Path(output).is_absolute() or not target.is_relative_to(out_dir.resolve()):
        raise SettingsError(f"output {output!r} is not inside the --out folder; give a path relative to it, "
                            "such as lesson1/intro.mp4")
    return target


def _row_argv(record: dict[str, object], known: dict[str, argparse.Action], base: Path, out_dir: Path
              ) -> tuple[str, ...]:
    argv = [str(base / str(record["image"]))]
    has_text_file = bool(str(record.get("text_file") or record.get("text-file") or "").strip())
    for column, value in record.items():
        empty = value is None or (isinstance(value, str) and not value.strip())
        # An empty cell is an option not given; but an empty text is the row's mistake, told as say tells it.
        if column in JOB_COLUMNS or (empty and (column != "text" or has_text_file or value is None)):
            continue
        action = known[column]
        if action.dest in _INPUT_FILES:
            value = str(base / str(value))
        argv += _flag(action, column, value)
    argv.append(f"--output={_inside(out_dir, str(record['output']))}")
    return tuple(argv)


def read_jobs(path: str | os.PathLike[str], out_dir: str | os.PathLike[str]) -> list[Job]:
    """Every row of the jobs file, each checked alone: a bad row is a :class:`Job` with its ``error``.

    Parameters
    ----------
    path : path-like
        A CSV file (UTF-8 or Big-5, a header line first) or JSON Lines (``.jsonl``: one object per line).
    out_dir : path-like
        The ``--out`` folder, which the ``output`` column is relative to.

    Raises
    ------
    SettingsError
        If the file cannot be read, or a column is unknown or missing (every row would fail).
    """
    path, out_dir = Path(path), Path(out_dir)
    base = path.resolve().parent
    parser = say_parser()
    known = _columns(parser)
    jobs: list[Job] = []
    seen: dict[Path, int] = {}
    hashes: dict[str, str | None] = {}
    csv_file = path.suffix.lower() not in (".jsonl", ".ndjson", ".json")
    for row, record in _records(path):
        if not csv_file or row == 1:  # a CSV header is checked once; each JSON object has its own columns
            _check_columns(set(record), known, path, "" if csv_file else f" line {row}")
        where = f"{path.name} {'row' if csv_file else 'line'} {row}"
        output = str(record.get("output") or "")
        try:
            argv = _row_argv(record, known, base, out_dir)
            target = _inside(out_dir, output)
            if target in seen:
                raise SettingsError(f"output {output!r} is also row {seen[target]}'s; give each job its own output")
            seen[target] = row
            args = parse_say(argv, parser)
            jobs.append(Job(row, where, output, argv, job_key(args, hashes)))
        except ImageTalkError as error:
            jobs.append(Job(row, where, output, error=str(error), exit_code=error.exit_code))
    return jobs


def _file_hash(path: str, cache: dict[str, str | None]) -> str | None:
    if path not in cache:
        try:
            cache[path] = hashlib.sha256(Path(path).read_bytes()).hexdigest()
        except OSError:
            cache[path] = None
    return cache[path]


def job_key(args: argparse.Namespace, cache: dict[str, str | None] | None = None) -> str | None:
    """A job's identity: sha256 of its input files' bytes, its text, its options and the Image Talk version.

    Every option takes part as parsed (its default filled in), so ``size=128`` and ``size=128.0`` or a
    column left empty and one set to the default are one job. Returns ``None`` if an input file cannot be
    read: that job runs, and fails with the message ``say`` gives.
    """
    cache = {} if cache is None else cache
    options = {name: value for name, value in vars(args).items() if name not in _INPUT_FILES and name != "output"}
    files: dict[str, str] = {}
    for name in _INPUT_FILES:
        if getattr(args, name, None):
            digest = _file_hash(getattr(args, name), cache)
            if digest is None:
                return None
            files[name] = digest
    payload = json.dumps({"version": __version__, "options": options, "files": files}, sort_keys=True,
                         ensure_ascii=False, default=repr)
    return hashlib.sha256(payload.encode("utf-8")).hexdigest()


def key_path(output: str | os.PathLike[str]) -> Path:
    """Where a finished output's key is kept: a hidden file beside it, ``.NAME.key``."""
    output = Path(output)
    return output.with_name(f".{output.name}.key")
