"""What a benchmark prints when it is done: a compact table (at most 120 columns, plain column
names) and where to find everything else."""

from __future__ import annotations

import shutil
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TextIO

from rich import box
from rich.console import Console
from rich.table import Table

from agents.evaluation.columns import TERMINAL_COLUMNS, shown

MAX_WIDTH = 120  # [characters]


def summary_table(rows: Sequence[dict]) -> Table:
    """The rows of :func:`~agents.evaluation.statistics.summarise` in :data:`TERMINAL_COLUMNS`."""
    table = Table(box=box.SIMPLE_HEAD, show_edge=False, pad_edge=False, header_style="bold")
    columns = shown(TERMINAL_COLUMNS, rows)
    for column in columns:
        text = column.header in ("agent", "suite")
        table.add_column(column.header, justify="left" if text else "right", no_wrap=True)
    for row in rows:
        table.add_row(*(column.cell(row) for column in columns))
    return table


def output_lines(out: Path, plots: Sequence[Path], videos: Sequence[Path]) -> list[tuple[str, str]]:
    """(what, where) of every output file worth opening."""
    lines = [
        ("report", f"{out / 'report.html'}  (open it in a browser)"),
        ("summary", f"{out / 'summary.md'}, summary.csv, summary_by_setting.csv"),
    ]
    if plots:
        lines.append(("plots", f"{out / 'plots'}/  ({', '.join(p.stem for p in plots)})"))
    if videos:
        lines.append(("videos", f"{out / 'videos'}/  ({len(videos)} MP4s: each agent's worst episodes)"))
    lines.append(("episodes", f"{out / 'episodes.jsonl'}, run.json"))
    return lines


def print_summary(
    rows: Sequence[dict], out: Path, plots: Sequence[Path], videos: Sequence[Path], file: TextIO | None = None
) -> None:
    """Print the table, at most :data:`MAX_WIDTH` characters wide, then the output files."""
    width = min(MAX_WIDTH, shutil.get_terminal_size((MAX_WIDTH, 24)).columns)
    console = Console(file=file or sys.stdout, width=width, markup=False, highlight=False, emoji=False)
    console.print(summary_table(rows))
    console.print()
    for what, where in output_lines(out, plots, videos):
        console.print(f"{what:<10}{where}", soft_wrap=True)
