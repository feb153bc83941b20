"""A study's section in a REPORT.md, between markers, replaced when the study runs again."""

from __future__ import annotations

import re
from pathlib import Path


def _markers(name: str) -> tuple[str, str]:
    return f"<!-- study:{name} -->", f"<!-- /study:{name} -->"


def write_section(report: Path, name: str, body: str) -> Path:
    """Put ``body`` into ``report`` as the section of study ``name``.

    An existing section of that study is replaced in place; otherwise the section is
    appended (a missing report is created with it alone). The rest of the file is kept.
    """
    start, end = _markers(name)
    block = f"{start}\n{body.rstrip()}\n{end}\n"
    text = report.read_text(encoding="utf-8") if report.exists() else ""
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
    text = report.read_text(encoding="utf-8")
    return [
        match.group(0).rstrip("\n")
        for match in re.finditer(
            r"<!-- study:(?P<name>[\w-]+) -->.*?<!-- /study:(?P=name) -->", text, re.DOTALL
        )
    ]
