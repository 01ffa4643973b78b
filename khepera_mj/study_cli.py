"""The ``khepera-mj sweep`` and ``khepera-mj report`` commands."""

from __future__ import annotations

import argparse
import contextlib
import signal
import sys
from pathlib import Path

from khepera_mj.backends import BACKENDS
from khepera_mj.jsonl import read_results
from khepera_mj.output import check_output_dir, check_output_path
from khepera_mj.runner import code_digest
from khepera_mj.study import StudyError, load_study
from khepera_mj.sweep import run_study


def cmd_sweep(args: argparse.Namespace) -> int:
    """``khepera-mj sweep STUDY``: run (or finish) a study; exit 130 when interrupted.

    SIGTERM (``timeout``, a batch scheduler) stops the study as cleanly as Ctrl-C does.
    """
    study = load_study(args.study)
    out = Path(args.out) if args.out else Path(f"{study.name}.jsonl")
    if out.suffix.lower() != ".jsonl":
        raise StudyError(f"--out {out}: expected a .jsonl file name")
    if args.workers is not None and args.workers < 1:
        raise StudyError(f"--workers {args.workers}: expected an integer >= 1")
    check_output_path(out, "--out" if args.out else "--out (default)")
    _note(
        f"{study.name}: {study.size} episodes ("
        + " x ".join([*(f"{len(v)} {k}" for k, v in study.axes), _count(len(study.seeds), "seed")])
        + f") of {study.base.name} -> {out}"
    )
    previous = signal.signal(signal.SIGTERM, _terminate_as_interrupt)
    try:
        summary = run_study(
            study,
            out,
            workers=args.workers,
            backend=args.backend,
            ray_address=args.ray_address,
            progress=not args.quiet,
        )
    finally:
        signal.signal(signal.SIGTERM, previous)
    rate = summary.ran / summary.wall_time_s * 60 if summary.wall_time_s > 0 else 0.0
    print(
        f"{study.name}: {_count(summary.ran, 'episode')} run ({summary.errors} failed, "
        f"{summary.skipped} already in {out}) in {summary.wall_time_s:.1f} s "
        f"({rate:.1f} episodes/min)"
        + (
            f"; {summary.foreign_rows} rows of other studies left alone"
            if summary.foreign_rows
            else ""
        )
    )
    if summary.other_code_rows:
        _note(
            f"khepera-mj: warning: {summary.other_code_rows} rows already in {out} were run by "
            f"other code (code_sha differs from {code_digest()}); delete them to rerun"
        )
    if summary.interrupted:
        missing = summary.total - summary.skipped - summary.ran
        _note(f"khepera-mj: interrupted: {missing} episodes left; rerun the same command to finish")
        return 130
    return 0


def _note(text: str) -> None:
    """A line on stderr that never stops the command (stderr may be closed or broken)."""
    if sys.stderr is not None:
        with contextlib.suppress(OSError, ValueError):
            print(text, file=sys.stderr, flush=True)


def _terminate_as_interrupt(signum, frame) -> None:
    raise KeyboardInterrupt


def cmd_report(args: argparse.Namespace) -> int:
    """``khepera-mj report RESULTS``: the summary table, and figures with ``--figure-dir``."""
    from khepera_mj.report import figure_notes, format_summary, plot_study, summarise

    rows = read_results(args.results)
    if not rows:
        raise StudyError(f"{args.results}: no rows")
    studies = sorted({str(r.get("study")) for r in rows})
    if args.study is not None:
        if args.study not in studies:
            raise StudyError(
                f"--study {args.study}: no rows of that study in {args.results} "
                f"(it holds: {', '.join(studies)})"
            )
        rows = [r for r in rows if str(r.get("study")) == args.study]
    elif len(studies) > 1:
        raise StudyError(
            f"{args.results}: holds rows of {len(studies)} studies ({', '.join(studies)}); "
            "pick one with --study NAME (their rows are not pooled)"
        )
    if args.figure_dir:
        check_output_dir(args.figure_dir, "--figure-dir")
    table = format_summary(summarise(rows))
    # The figures are written before anything is printed: a closed stdout loses none.
    written = plot_study(rows, args.figure_dir) if args.figure_dir else []
    versions = sorted({str(r.get("code_sha")) for r in rows})
    if len(versions) > 1:
        _note(
            f"khepera-mj: warning: {args.results} mixes rows of {len(versions)} code versions "
            f"(code_sha {', '.join(versions)})"
        )
    print(table)
    if args.figure_dir:
        for note in figure_notes(rows):
            print(f"figures: {note}")
    for path in written:
        print(f"wrote {path}")
    return 0


def add_backend_args(p: argparse.ArgumentParser) -> None:
    """``--backend``, ``--ray-address`` and ``--quiet``: how a command runs its episodes."""
    p.add_argument(
        "--backend",
        choices=BACKENDS,
        default="process",
        help="run the episodes in a local process pool (default) or as Ray tasks",
    )
    p.add_argument(
        "--ray-address", metavar="ADDR", help="a running Ray cluster (default: a local Ray)"
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def add_commands(sub: argparse._SubParsersAction) -> None:
    """Registers ``sweep`` and ``report`` on the ``khepera-mj`` subcommand parser."""
    p = sub.add_parser("sweep", help="run a robustness study: every combination of its axes")
    p.add_argument("study", metavar="STUDY", help="a built-in study (slip-s1) or a study file")
    p.add_argument(
        "--out", metavar="RESULTS.jsonl", help="results file (default: STUDY-NAME.jsonl)"
    )
    p.add_argument("--workers", type=int, metavar="N", help="parallel episodes (default: all CPUs)")
    add_backend_args(p)
    p.set_defaults(func=cmd_sweep)

    p = sub.add_parser("report", help="summary table and figures of a study's results")
    p.add_argument("results", metavar="RESULTS", help="a results file written by sweep")
    p.add_argument("--figure-dir", metavar="DIR", help="write PNG figures here")
    p.add_argument(
        "--study", metavar="NAME", help="the study to report when the file holds several"
    )
    p.set_defaults(func=cmd_report)


def _count(n: int, noun: str) -> str:
    """``1 seed``, ``10 seeds``."""
    return f"{n} {noun}" if n == 1 else f"{n} {noun}s"
