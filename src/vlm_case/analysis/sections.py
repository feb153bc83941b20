"""A study's files: its section in a REPORT.md (between markers, replaced when the study
runs again) and its CSV tables."""

from __future__ import annotations

import csv
import math
import os
import re
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any

from vlm_case.user_files import read_text_file

REPORT_MAX_BYTES = 16 << 20
"""The largest REPORT.md a study adds its section to (the full reproduction's is 80 kB)."""


def _markers(name: str) -> tuple[str, str]:
    return f"<!-- study:{name} -->", f"<!-- /study:{name} -->"


def write_section(report: Path, name: str, body: str) -> Path:
    """Put ``body`` into ``report`` as the section of study ``name``.

    An existing section of that study is replaced in place; otherwise the section is
    appended (a missing report is created with it alone). The rest of the file is kept.
    """
    start, end = _markers(name)
    block = f"{start}\n{body.rstrip()}\n{end}\n"
    text = read_text_file(report, "report", max_bytes=REPORT_MAX_BYTES) if report.exists() else ""
    pattern = re.compile(re.escape(start) + r".*?" + re.escape(end) + r"\n?", re.DOTALL)
    if pattern.search(text):
        text = pattern.sub(lambda _: block, text, count=1)
    else:
        text = (text.rstrip() + "\n\n" if text.strip() else "") + block
    partial = report.with_name(f".{report.name}.partial")
    partial.write_text(text, encoding="utf-8")
    partial.replace(report)
    return report


def study_sections(report: Path) -> list[str]:
    """Every study section ``report`` holds, markers included, in order (none if absent)."""
    if not report.exists():
        return []
    text = read_text_file(report, "report", max_bytes=REPORT_MAX_BYTES)
    return [
        match.group(0).rstrip("\n")
        for match in re.finditer(
            r"<!-- study:(?P<name>[\w-]+) -->.*?<!-- /study:(?P=name) -->", text, re.DOTALL
        )
    ]


def rounded(value: float, digits: int = 1) -> float | None:
    """A measure for a CSV cell: rounded, or None (an empty cell) when not finite."""
    return None if not math.isfinite(value) else round(value, digits)


def formatted(value: float, digits: int) -> str:
    """A measure for a markdown table cell: fixed digits, or ``-`` when not finite."""
    return "-" if not math.isfinite(value) else f"{value:.{digits}f}"


def paragraph(text: str) -> str:
    """``text`` as one markdown paragraph: its lines joined, single-spaced."""
    return " ".join(text.split())


def study_section(title: str, intro: str, *blocks: list[str]) -> str:
    """A study's REPORT section: its title, its opening paragraph, then each block of lines
    (findings, tables, sub-sections), a blank line after each."""
    lines = [f"## {title}", "", paragraph(intro), ""]
    for block in blocks:
        lines += [*block, ""]
    return "\n".join(lines)


def markdown_table(headers: Sequence[str], rows: Iterable[Sequence[object]]) -> list[str]:
    """A markdown table's lines: the header, the rule, and a line per row of cells."""
    lines = ["| " + " | ".join(headers) + " |", "| " + " | ".join("---" for _ in headers) + " |"]
    lines += ["| " + " | ".join(str(cell) for cell in row) + " |" for row in rows]
    return lines


def write_rows_csv(rows: list[dict[str, Any]], path: Path) -> Path:
    """``rows`` (dicts with the same keys) as a CSV file, written whole or not at all; a
    header-less empty file when there are none."""
    partial = path.with_name(f".{path.name}.partial")
    with partial.open("w", newline="", encoding="utf-8") as stream:
        if rows:
            writer = csv.DictWriter(stream, fieldnames=list(rows[0]))
            writer.writeheader()
            writer.writerows(rows)
    partial.replace(path)
    return path


def figure_links(figures: list[Path], report_dir: Path) -> list[str]:
    """Markdown image lines for the PNG figures, relative to ``report_dir``."""
    lines = []
    for path in figures:
        if path.suffix == ".png":
            link = Path(os.path.relpath(path, report_dir)).as_posix()
            lines += [f"![{path.stem}]({link})", ""]
    return lines


def write_study_outputs(
    out: Path,
    study: str,
    tables: dict[str, list[dict[str, Any]]],
    figures: list[Path],
    section: Callable[[Path], str],
    report: Path | None,
    missing: int,
) -> list[Path]:
    """A study's CSV tables (file name -> rows) in ``out`` and its REPORT section.

    Args:
        section: the section's markdown, given the report's folder (figure links are
            relative to it).
        report: the REPORT.md to write into (default ``out/REPORT.md``).
        missing: planned runs that raised an error (noted under the section).

    Returns:
        The files written: the tables, the figures, the report.
    """
    files = [write_rows_csv(rows, out / name) for name, rows in tables.items()]
    files += figures
    report_path = report or out / "REPORT.md"
    body = section(report_path.parent)
    if missing:
        body += f"\n{missing} planned run(s) raised an error and are missing.\n"
    files.append(write_section(report_path, study, body))
    return files
