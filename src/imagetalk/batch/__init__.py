"""``imagetalk batch``: thousands of talking videos from a jobs file, on this machine or a Ray cluster.

A front end on the composition layer, like the CLI: each job is one ``imagetalk say``
(:func:`imagetalk.say_command.run_say`), its row read by the say command's own parser.

    jobs.csv -> read_jobs (checked rows, keys) -> skip the finished -> engine (local pool | Ray actors)
             -> run_task in a worker (atomic video, then its key) -> results.jsonl, progress, summary

This module only declares the command; the work is imported when it runs, so ``imagetalk --help``
stays light.
"""

from __future__ import annotations

import argparse

__all__ = ["add_batch_command", "run_batch_command"]

_EPILOG = """\
the jobs file (CSV in UTF-8 or Big-5, or JSON Lines), one video per row:
  image,text,output,voice,size
  faces/teacher.jpg,今天我們學習分數。,lesson01.mp4,zf_xiaobei,512
  faces/teacher.jpg,分數有分子和分母。,lesson02.mp4,,
  required: image, text (or text_file) and output; any other column is a 'say' option by its
  own name (voice, rate, fps, size, seed, emotion, mask, box, face, audio, no_blink, ...).
  Input paths are relative to the jobs file, outputs relative to --out.

examples:
  imagetalk batch jobs.csv --out videos/                 every core of this machine
  imagetalk batch jobs.csv --out videos/ --dry-run       check every row, faces found, render nothing
  imagetalk batch jobs.csv --out /shared/videos --ray auto   on the Ray cluster this machine is part of

A finished job (its video there, its key the same) is skipped: run again after a crash, or with more
rows, and only the rest is made (--force redoes all). Report: DIR/results.jsonl. Exit code 0 if every
job succeeded, 1 if any failed, 2 if the jobs file or an option cannot be used.
"""


def add_batch_command(commands) -> None:
    """The ``batch`` subcommand and its options."""
    batch = commands.add_parser("batch", help="many videos from a jobs file (CSV or JSON Lines), locally or on Ray",
                                description="Make one video per row of JOBS (a face, a text, an output and any\n"
                                "'say' option), in parallel on this machine or on a Ray cluster; resumable.",
                                epilog=_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    batch.add_argument("jobs", metavar="JOBS", help="the jobs file: .csv (UTF-8 or Big-5) or .jsonl")
    batch.add_argument("--out", required=True, metavar="DIR", help="the folder the videos and results.jsonl go "
                       "to (made if missing); with --ray, storage every node shares at the same path")
    batch.add_argument("--workers", type=int, metavar="N", help="how many jobs at once: default one per core of "
                       "this machine, or per CPU of the Ray cluster")
    batch.add_argument("--ray", metavar="auto|ADDRESS", help="run on a Ray cluster: auto, or the head's "
                       "HOST:PORT (pip install 'imagetalk[ray]'; token authentication through RAY_AUTH_TOKEN)")
    batch.add_argument("--retries", type=int, default=2, metavar="N", help="send a job again up to N times when "
                       "its worker is lost (killed, out of memory); a job's own mistake is never retried "
                       "(default 2)")
    batch.add_argument("--force", action="store_true", help="redo every job, even those already made")
    batch.add_argument("--fail-fast", action="store_true", help="stop at the first failed job")
    batch.add_argument("--dry-run", action="store_true", help="check every row (files, options, faces found) "
                       "without speaking or rendering")
    batch.add_argument("--quiet", action="store_true", help="no progress bar")


def run_batch_command(args: argparse.Namespace) -> int:
    """Run ``imagetalk batch`` with parsed ``args``; return the exit code."""
    from imagetalk.batch.run import BatchOptions, run_batch
    from imagetalk.errors import SettingsError

    if args.workers is not None and args.workers < 1:
        raise SettingsError(f"--workers {args.workers} is out of range; use 1 or more")
    if args.retries < 0:
        raise SettingsError(f"--retries {args.retries} is out of range; use 0 or more")
    options = BatchOptions(workers=args.workers, ray=args.ray, retries=args.retries, force=args.force,
                           fail_fast=args.fail_fast, dry_run=args.dry_run, quiet=args.quiet)
    try:
        return run_batch(args.jobs, args.out, options)
    except KeyboardInterrupt:  # Ctrl-C or kill: the jobs under way are stopped and their temporary parts removed
        import sys

        print("imagetalk: interrupted; the videos finished so far are kept (see results.jsonl), the rest are not "
              "written; run the same command again to resume", file=sys.stderr)
        return 130
