"""``vlm-case context eval``: any backend scored through the one evaluation path."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from vlm_case.cli.main import main
from vlm_case.context.labels import ALL_CONTEXTS
from vlm_case.dataset.records import record_for, write_split


@pytest.fixture
def folder(tmp_path: Path) -> Path:
    """Every context once, on plain 64 x 36 images (the stand-ins never look at them)."""
    (tmp_path / "images").mkdir()
    records = []
    for index, context in enumerate(ALL_CONTEXTS):
        name = f"images/{index:03d}.png"
        Image.fromarray(np.full((36, 64, 3), index, np.uint8)).save(tmp_path / name)
        records.append(record_for(name, context))
    write_split(tmp_path / "test.jsonl", records)
    return tmp_path


def _row(capsys: pytest.CaptureFixture[str]) -> dict[str, object]:
    return json.loads(capsys.readouterr().out.strip().splitlines()[-1])  # type: ignore[no-any-return]


def test_the_oracle_reads_every_frame_right(
    folder: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["context", "eval", "--context", "oracle", "--data", str(folder), "--json"]) == 0
    row = _row(capsys)
    assert row["frames"] == len(ALL_CONTEXTS)
    assert row["all_fields_accuracy"] == 1.0
    assert (folder / "predictions-test.jsonl").is_file()


def test_the_surrogate_scores_near_its_configured_accuracy(
    folder: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    config = tmp_path / "c.yaml"
    config.write_text(
        "context:\n  surrogate: {road_surface_accuracy: 0.5, weather_accuracy: 1.0,"
        " time_of_day_accuracy: 1.0, illumination_accuracy: 1.0}\n"
    )
    argv = ["--config", str(config), "context", "eval", "--context", "surrogate"]
    assert main([*argv, "--data", str(folder), "--json"]) == 0
    row = _row(capsys)
    accuracy = row["field_accuracy"]
    assert isinstance(accuracy, dict)
    assert accuracy["weather"] == 1.0
    assert accuracy["illumination_assistance"] == 1.0
    # 162 draws at p = 0.5: within 0.5 +- 0.16 (four standard deviations).
    assert 0.34 <= accuracy["road_surface"] <= 0.66
    assert row["all_fields_accuracy"] == accuracy["road_surface"]


def test_a_backend_that_cannot_be_built_exits_with_its_reason(
    folder: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    config = tmp_path / "c.yaml"
    config.write_text(
        f"context:\n  transformers: {{model: {tmp_path / 'nowhere'}, local_files_only: true}}\n"
    )
    argv = ["--config", str(config), "context", "eval", "--context", "transformers"]
    code = main([*argv, "--data", str(folder)])
    assert code == 2
    assert "nowhere" in capsys.readouterr().err
