"""Table 1 for the context backends: the embedded classifier scored beside the paper's VLMs.

The classifier is scored on frames it never saw: a dataset rendered from another seed over the
last 30 % of each route (the shipped model was trained on seed 0 over the first 70 %), at the
paper's 1280x720. The paper's rows are its published Qwen3-VL results; the surrogate backend
samples the LoRA row's accuracies by construction, so it has no row of its own.
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass
from pathlib import Path

from vlm_case.analysis.tables import published_csv

HELD_OUT_SEED = 7
HELD_OUT_SPAN = (0.7, 1.0)
SIZE = (1280, 720)


@dataclass(frozen=True)
class PerceptionRow:
    """One row of Table 1 (accuracies in %, inference in s)."""

    model: str
    variant: str
    fields: tuple[float, float, float, float]
    overall: float
    inference_s: float
    frames: int | None = None  # None: the paper's row


def published_rows() -> list[PerceptionRow]:
    """The paper's Table 1."""
    text = published_csv("vlm_accuracy.csv")
    rows = []
    for row in csv.DictReader(io.StringIO(text)):
        fields = tuple(
            float(row[k]) for k in ("Road surface", "Weather", "Time of day", "Illumination")
        )
        assert len(fields) == 4
        rows.append(
            PerceptionRow(
                row["Model"],
                row["Variant"],
                (fields[0], fields[1], fields[2], fields[3]),
                float(row["Overall"]),
                float(row["Inference (s)"]),
            )
        )
    return rows


def classifier_row(
    directory: Path, frames: int, weights: str | None, workers: int
) -> PerceptionRow:
    """Render (or finish rendering) the held-out frames into ``directory`` and score the
    classifier on all of them (its per-frame predictions beside them)."""
    from vlm_case.context.backends.classifier import ClassifierBackend
    from vlm_case.dataset.render import render_dataset
    from vlm_case.perception.evaluate import evaluate_folder, write_predictions

    render_dataset(
        directory,
        frames,
        size=SIZE,
        seed=HELD_OUT_SEED,
        workers=workers,
        progress=None,
        route_span=HELD_OUT_SPAN,
    )
    reader = ClassifierBackend.load(weights)
    evaluation = evaluate_folder(reader, directory, "all")
    write_predictions(evaluation, directory / "predictions-all.jsonl")
    accuracy = evaluation.field_accuracy
    return PerceptionRow(
        "vlm-case classifier" if weights is None else f"classifier ({Path(weights).name})",
        "embedded, NumPy",
        (
            100.0 * accuracy["road_surface"],
            100.0 * accuracy["weather"],
            100.0 * accuracy["time_of_day"],
            100.0 * accuracy["illumination_assistance"],
        ),
        100.0 * evaluation.all_fields_accuracy,
        evaluation.mean_inference_s,
        evaluation.frames,
    )


HEADERS = (
    "Model",
    "Variant",
    "Frames",
    "Road surface",
    "Weather",
    "Time of day",
    "Illumination",
    "Overall",
    "Inference (s)",
)


def _cells(row: PerceptionRow) -> list[str]:
    inference = f"{row.inference_s:.2f}" if row.frames is None else f"{row.inference_s:.4f}"
    return [
        row.model,
        row.variant,
        "paper" if row.frames is None else str(row.frames),
        *(f"{value:.2f}" for value in row.fields),
        f"{row.overall:.2f}",
        inference,
    ]


def table1_csv(rows: list[PerceptionRow]) -> str:
    """Table 1 as CSV."""
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(HEADERS)
    writer.writerows(_cells(row) for row in rows)
    return buffer.getvalue()


def table1_latex(rows: list[PerceptionRow]) -> str:
    """Table 1 as a booktabs ``tabular``."""
    lines = [
        "\\begin{tabular}{llrrrrrrr}",
        "\\toprule",
        " & ".join(HEADERS) + " \\\\",
        "\\midrule",
        *(" & ".join(_cells(row)) + " \\\\" for row in rows),
        "\\bottomrule",
        "\\end{tabular}",
    ]
    return "\n".join(lines) + "\n"


def table1_markdown(rows: list[PerceptionRow]) -> str:
    """Table 1 in Markdown."""
    lines = ["| " + " | ".join(HEADERS) + " |", "| --- | --- |" + " ---: |" * 7]
    lines += ["| " + " | ".join(_cells(row)) + " |" for row in rows]
    return "\n".join(lines) + "\n"


def write_table1(rows: list[PerceptionRow], directory: Path) -> list[Path]:
    """Table 1 as CSV, Markdown and LaTeX in ``directory``."""
    directory.mkdir(parents=True, exist_ok=True)
    written = []
    for render, extension in ((table1_csv, "csv"), (table1_markdown, "md"), (table1_latex, "tex")):
        path = directory / f"table1_context.{extension}"
        path.write_text(render(rows), encoding="utf-8")
        written.append(path)
    return written
