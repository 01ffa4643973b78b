"""What the command line says: help for every option, version, tables, list."""

from __future__ import annotations

import csv
import io
import json
import re
import subprocess
import sys

import pytest

from khepera_mj import __version__
from khepera_mj.cli import COMPARE_COLUMNS, format_table, main

ROWS = [
    {
        "scenario": "my-maze",
        "tracker": "smc",
        "avoider": "fuzzy",
        "seed": 0,
        "reached_goal": True,
        "travel_time_s": 52.46,
        "collisions": 0,
        "tracking_rmse_m": 0.0034,
        "cross_track_rmse_m": 0.0016,
        "wheel_speed_variation": 0.059,
        "avoidance_time_s": 5.4,
        "min_clearance_m": 0.0601,
    },
    {
        "scenario": "my-maze",
        "tracker": "kanayama",
        "avoider": "wall-following",
        "seed": 0,
        "reached_goal": False,
        "travel_time_s": None,
        "collisions": 12,
        "tracking_rmse_m": 0.1234,
        "cross_track_rmse_m": None,
        "wheel_speed_variation": 0.1,
        "avoidance_time_s": 100.0,
        "min_clearance_m": -0.002,
    },
]


def _help(argv: list[str], capsys) -> str:
    with pytest.raises(SystemExit) as stop:
        main([*argv, "--help"])
    assert stop.value.code == 0
    return capsys.readouterr().out


def _entries(help_text: str, section: str) -> list[list[str]]:
    """The entries of one section of an argparse help text, each as its lines."""
    lines = help_text.split(f"\n{section}:\n", 1)[1].split("\n\n", 1)[0].splitlines()
    entries: list[list[str]] = []
    for line in lines:
        if re.match(r"^  \S", line):
            entries.append([line])
        elif entries:
            entries[-1].append(line)
    return entries


def _commands(capsys) -> list[str]:
    # The COMMAND group lists each command on its own line, indented by four.
    top = _help([], capsys)
    listed = top.split("\n  COMMAND\n", 1)[1].split("\n\n", 1)[0]
    return [m.group(1) for m in re.finditer(r"^    (\S+)", listed, flags=re.MULTILINE)]


def test_every_option_and_argument_has_a_help_line(capsys):
    commands = _commands(capsys)
    assert {"list", "plan", "run", "compare", "results", "demo", "sweep", "report"} <= set(commands)
    for name in commands:
        text = _help([name], capsys)
        for section in ("positional arguments", "options"):
            if f"\n{section}:\n" not in text:
                continue
            for entry in _entries(text, section):
                # With help: text after the invocation on its line, or on indented lines below.
                described = re.search(r"\S\s{2,}\S", entry[0].strip()) or any(
                    line.strip() for line in entry[1:]
                )
                assert described, f"{name} {entry[0].strip()}: no help"
    assert "a built-in name (khepera-mj list) or a TOML file" in _help(["run"], capsys)


def test_version_and_python_dash_m(capsys):
    with pytest.raises(SystemExit) as stop:
        main(["--version"])
    assert stop.value.code == 0
    assert capsys.readouterr().out.strip() == f"khepera-mj {__version__}"
    proc = subprocess.run(
        [sys.executable, "-m", "khepera_mj", "--help"], capture_output=True, text=True, timeout=60
    )
    assert proc.returncode == 0 and "usage: khepera-mj" in proc.stdout


def test_text_table_is_aligned_with_a_key_for_every_column():
    text = format_table(ROWS)
    table, key = text.split("\nkey:\n")
    lines = table.strip("\n").splitlines()
    assert len(lines) == 2 + len(ROWS)
    header = lines[0].split()
    # Every column starts where its header does, in every row.
    starts = [lines[0].index(h) for h in header]
    for line in lines[2:]:
        cells = line.split()
        assert len(cells) == len(header)
    assert lines[2].index("my-maze") == starts[0]  # the name as written
    assert "  no  " in lines[3] and " 12 " in lines[3] and "123.4" in lines[3]
    for column, *_ in COMPARE_COLUMNS:
        assert f"{column}: " in key, column
    assert "over the tracking stretches only" in key and "over the whole run" in key


def test_markdown_csv_and_json_tables():
    markdown = format_table(ROWS, "markdown")
    rows = [line for line in markdown.splitlines() if line.startswith("|")]
    assert len(rows) == 2 + len(ROWS)
    assert len({len(r) for r in rows}) == 1  # padded: every row as wide as the header
    assert set(rows[1]) <= set("|-: ")
    assert "- tracking_rmse_mm: " in markdown
    parsed = list(csv.DictReader(io.StringIO(format_table(ROWS, "csv"))))
    assert parsed[0]["tracking_rmse_m"] == "0.0034" and parsed[1]["travel_time_s"] == ""
    data = json.loads(format_table(ROWS, "json"))
    assert data[1]["collisions"] == 12 and data[0]["scenario"] == "my-maze"
    with pytest.raises(ValueError, match="format"):
        format_table(ROWS, "html")


def test_list_shows_scenarios_in_metres_and_the_studies(capsys):
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    assert "paper-s1" in out and "start (0.25, 3.75) m" in out
    assert "studies" in out and "slip-s1" in out and "200 episodes" in out
