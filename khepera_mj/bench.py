"""``khepera-mj bench``: tracker x avoider pairs ranked on a suite of generated worlds.

A suite is a study over generated worlds (:mod:`khepera_mj.suites`; built-ins ``mazes-100`` and
``clutter-100``). ``bench`` runs the chosen pairs on every world through the study runner (so
it resumes like any sweep: a rerun skips the episodes already in the results file, and
``khepera-mj sweep SUITE`` writes the same rows), then ranks the pairs, prints the tables and
optionally writes the figures and the README section. The statistics, tables, figures and README
section are in :mod:`khepera_mj.leaderboard`; its public names are importable from here too.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import os
import platform
import signal
import sys
from collections.abc import Sequence
from pathlib import Path

from khepera_mj.leaderboard import (
    BEGIN,
    DIFFICULTY_METRICS,
    END,
    Z95,
    compare_runs,
    comparison_table,
    leaderboard,
    leaderboard_table,
    mean_interval,
    median_interval,
    pair_of,
    paired,
    paired_table,
    plot_difficulty,
    readme_section,
    wilson_interval,
    write_readme,
)
from khepera_mj.scenario import AVOIDERS, TRACKERS
from khepera_mj.sweep import Study, StudyError, load_study, read_results, run_study

__all__ = [
    "ALL_PAIRS",
    "BEGIN",
    "DIFFICULTY_METRICS",
    "END",
    "Z95",
    "PairSelection",
    "add_command",
    "cmd_bench",
    "compare_runs",
    "comparison_table",
    "leaderboard",
    "leaderboard_table",
    "mean_interval",
    "median_interval",
    "pair_of",
    "paired",
    "paired_table",
    "parse_pairs",
    "plot_difficulty",
    "readme_section",
    "selection",
    "wilson_interval",
    "write_readme",
]

ALL_PAIRS = tuple(f"{t}+{a}" for t in TRACKERS for a in AVOIDERS)


def parse_pairs(text: str | None) -> tuple[str, ...]:
    """``smc+fuzzy,fuzzy+wall-following`` (default: all six) as a tuple of pair names.

    Raises:
        StudyError: A pair that is not ``TRACKER+AVOIDER`` of known names.
    """
    if not text:
        return ALL_PAIRS
    pairs = []
    for item in text.split(","):
        item = item.strip()
        tracker, _, avoider = item.partition("+")
        if tracker not in TRACKERS or avoider not in AVOIDERS:
            raise StudyError(
                f"--pairs {item}: expected TRACKER+AVOIDER with TRACKER one of "
                f"{', '.join(TRACKERS)} and AVOIDER one of {', '.join(AVOIDERS)}"
            )
        if item not in pairs:
            pairs.append(item)
    return tuple(pairs)


@dataclasses.dataclass(frozen=True, eq=False)
class PairSelection:
    """A study restricted to some tracker x avoider pairs (what :func:`run_study` runs).

    The study's own tracker and avoider axes are used when it has them; a study that sweeps
    neither gets both, over every tracker and avoider, first.
    """

    study: Study
    pairs: tuple[str, ...]

    @property
    def name(self) -> str:
        """The study's name (its rows are the study's rows)."""
        return self.study.name

    def episodes(self) -> list:
        """The study's episodes of the chosen pairs, in study order."""
        episodes = [e for e in self.study.episodes() if pair_of(e.header()) in self.pairs]
        found = {pair_of(e.header()) for e in episodes}
        missing = [p for p in self.pairs if p not in found]
        if missing:
            raise StudyError(
                f"{self.study.source}: the study has no episodes of {', '.join(missing)} "
                "(its tracker/avoider axes or fixed values leave them out)"
            )
        return episodes


def selection(study: Study, pairs: Sequence[str]) -> PairSelection:
    """The study with tracker and avoider axes (added when it sweeps neither), restricted."""
    keys = {key for key, _ in study.axes} | {key for key, _ in study.fixed}
    if "navigator.tracker" not in keys and "navigator.avoider" not in keys:
        study = dataclasses.replace(
            study,
            axes=(
                *study.axes,
                ("navigator.tracker", TRACKERS),
                ("navigator.avoider", AVOIDERS),
            ),
        )
    return PairSelection(study, tuple(pairs))


def rows_ran(rows: list[dict]) -> str:
    """When and where the rows ran, from their ``finished_utc`` and ``host`` fields (rows
    written before those fields existed are counted as not recorded)."""
    stamps = sorted(str(r["finished_utc"]) for r in rows if r.get("finished_utc"))
    hosts = sorted({str(r["host"]) for r in rows if r.get("host")})
    missing = len(rows) - len(stamps)
    parts = []
    if stamps:
        span = stamps[0] if stamps[0] == stamps[-1] else f"{stamps[0]} to {stamps[-1]}"
        parts.append(f"rows finished {span} on {', '.join(hosts)}")
    if missing:
        parts.append(f"{missing} rows without a record of when or where they ran")
    return "; ".join(parts)


def _machine() -> str:
    model = ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    cpus = f"{os.cpu_count()} CPUs" + (f", {model}" if model else "")
    system = f"{platform.system()} {platform.release()}, Python {platform.python_version()}"
    return f"{platform.node() or 'unknown host'} ({cpus}; {system})"


def cmd_bench(args: argparse.Namespace) -> int:
    """``khepera-mj bench SUITE...``: run (or finish) the suites, print the leaderboards."""
    from khepera_mj.study_cli import _terminate_as_interrupt

    pairs = parse_pairs(args.pairs)
    if args.workers is not None and args.workers < 1:
        raise StudyError(f"--workers {args.workers}: expected an integer >= 1")
    if args.out and len(args.suites) > 1:
        raise StudyError("--out: only with a single SUITE (each suite has its own results file)")
    if args.out and Path(args.out).suffix.lower() != ".jsonl":
        raise StudyError(f"--out {args.out}: expected a .jsonl file name")
    if args.readme and not args.figure_dir:
        raise StudyError("--readme: needs --figure-dir (the README shows the figures)")
    if args.against and len(args.suites) > 1:
        raise StudyError("--against: only with a single SUITE (the baseline is one suite's rows)")
    baseline = read_results(args.against) if args.against else None
    studies = [load_study(name) for name in args.suites]
    blocks = []
    status = 0
    for study in studies:
        chosen = selection(study, pairs)
        out = Path(args.out) if args.out else Path(args.results_dir) / f"{study.name}.jsonl"
        begin = datetime.datetime.now(datetime.UTC)
        summary = None
        if not args.no_run:
            print(
                f"{study.name}: {len(pairs)} pairs x {study.family.size if study.family else 1} "
                f"worlds -> {out}",
                file=sys.stderr,
            )
            previous = signal.signal(signal.SIGTERM, _terminate_as_interrupt)
            try:
                summary = run_study(
                    chosen,  # type: ignore[arg-type]  (a Study restricted to some pairs)
                    out,
                    workers=args.workers,
                    backend=args.backend,
                    ray_address=args.ray_address,
                    progress=not args.quiet,
                )
            finally:
                signal.signal(signal.SIGTERM, previous)
        if summary is not None and summary.interrupted and summary.ran + summary.skipped == 0:
            print(
                f"khepera-mj: interrupted before an episode of {study.name} finished",
                file=sys.stderr,
            )
            return 130
        keys = {e.key for e in chosen.episodes()}
        rows = (
            [r for r in read_results(out) if r.get("study") == study.name and r.get("key") in keys]
            if out.exists()
            else []
        )
        if not rows:
            raise StudyError(
                f"{out}: no rows of {study.name} for these pairs (run without --no-run)"
            )
        board = leaderboard(rows)
        compared = paired(rows)
        done = len(rows)
        total = len(keys)
        when = begin.strftime("%Y-%m-%d %H:%M UTC")
        ran = (
            f"this run: {summary.ran} episodes in {summary.wall_time_s:.0f} s with "
            f"{args.workers or os.cpu_count()} workers ({summary.skipped} already done)"
            if summary
            else "no episodes run (--no-run)"
        )
        codes = sorted({str(r.get("code_sha")) for r in rows})
        print(f"\n{study.name}: {done} of {total} episodes ({ran})")
        print(leaderboard_table(board))
        if compared:
            print("\nfuzzy avoider against wall-following, same tracker, same worlds:")
            print(paired_table(compared))
        if baseline is not None:
            against = compare_runs(rows, baseline)
            if not against["matched"]:
                raise StudyError(
                    f"--against {args.against}: no episode in common with the rows of "
                    f"{study.name} (episodes match by key and config_sha)"
                )
            print(
                f"\nagainst {args.against}, episode by episode: {against['matched']} episodes in "
                f"both ({against['only_run']} only here, {against['only_baseline']} only there, "
                f"{against['other_config']} with the same key but another configuration); "
                "counts are here / there:"
            )
            print(comparison_table(against))
        figure = None
        if args.figure_dir:
            figure = plot_difficulty(
                rows, Path(args.figure_dir) / f"bench-{study.name}.png", study.name
            )
            print(f"wrote {figure}")
        if args.readme:
            rel = os.path.relpath(figure, Path(args.readme).resolve().parent) if figure else None
            block = [
                f"**{study.name}** ({study.description}): {done} of {total} episodes; "
                + (
                    f"run started {when} on {_machine()}; {ran}"
                    if summary
                    else f"section written {when} from the rows already there (--no-run)"
                )
                + f"; {rows_ran(rows)}; rows by code {', '.join(codes)}.",
                "",
                leaderboard_table(board, markdown=True),
            ]
            if compared:
                block += [
                    "",
                    "Fuzzy avoider against wall-following (same tracker, same worlds):",
                    "",
                    paired_table(compared, markdown=True),
                ]
            if rel:
                block += [
                    "",
                    f"![{study.name}: success and time against difficulty]({Path(rel).as_posix()})",
                ]
            blocks.append("\n".join(block))
        if summary is not None and summary.interrupted:
            status = 130
            break
        if done < total:
            print(
                f"khepera-mj: {total - done} episodes of {study.name} not run yet; rerun to finish",
                file=sys.stderr,
            )
    if args.readme and blocks:
        write_readme(args.readme, readme_section(blocks))
        print(f"wrote the bench section of {args.readme}")
    return status


def add_command(sub: argparse._SubParsersAction) -> None:
    """Registers ``bench`` on the ``khepera-mj`` subcommand parser."""
    from khepera_mj.study_cli import add_backend_args

    p = sub.add_parser(
        "bench",
        help="rank tracker x avoider pairs on a suite of generated worlds (mazes-100, clutter-100)",
    )
    p.add_argument("suites", nargs="+", metavar="SUITE", help="a built-in suite or a study file")
    p.add_argument(
        "--pairs",
        metavar="T+A,...",
        help="pairs to run (default: all six), e.g. smc+fuzzy,smc+wall-following",
    )
    p.add_argument("--workers", type=int, metavar="N", help="parallel episodes (default: all CPUs)")
    p.add_argument(
        "--out",
        metavar="RESULTS.jsonl",
        help="results file (one SUITE only; default: RESULTS-DIR/SUITE.jsonl)",
    )
    p.add_argument(
        "--results-dir", default=".", metavar="DIR", help="where the results files go (default: .)"
    )
    p.add_argument("--figure-dir", metavar="DIR", help="write bench-SUITE.png here")
    p.add_argument(
        "--readme", metavar="README.md", help="rewrite its bench section (needs --figure-dir)"
    )
    p.add_argument(
        "--no-run", action="store_true", help="only the leaderboard of the rows already there"
    )
    p.add_argument(
        "--against",
        metavar="BASELINE.jsonl",
        help="compare episode by episode with another run of the same episodes (one SUITE only)",
    )
    add_backend_args(p)
    p.set_defaults(func=cmd_bench)
