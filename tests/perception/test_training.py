"""Training the embedded classifier on frames rendered here, and the one evaluation path."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from vlm_case.cli.main import main
from vlm_case.context.backends.classifier import ClassifierBackend
from vlm_case.dataset.render import render_dataset
from vlm_case.perception.evaluate import evaluate_folder
from vlm_case.sim.camera.renderer import Renderer

pytest.importorskip("torch")


@pytest.fixture(scope="module")
def small_dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    try:
        Renderer(16, 16).close()
    except Exception as error:  # no EGL here: the renderer fixture's rule applies
        import os

        if os.environ.get("VLM_CASE_REQUIRE_RENDERER"):
            raise
        pytest.skip(f"no headless OpenGL here: {error}")
    out = tmp_path_factory.mktemp("frames") / "data"
    render_dataset(out, 1056, (320, 180), seed=3, workers=2, progress=None)
    return out


def test_the_classifier_learns_the_context_from_rendered_frames(
    small_dataset: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    weights = tmp_path / "weights.npz"
    code = main(
        [
            "classifier",
            "train",
            "--data",
            str(small_dataset),
            "--out",
            str(weights),
            "--epochs",
            "20",
            "--quiet",
            "--json",
        ]
    )
    assert code == 0
    report = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert report["train_frames"] == 845
    # Held out: the test split, never seen in training or selection. With 845 frames and
    # 20 epochs this reached 93.3 % all-fields here (the full dataset reaches 99.6 %); the
    # margin is for other CPUs' arithmetic.
    evaluation = evaluate_folder(ClassifierBackend.load(weights), small_dataset, "test")
    assert evaluation.frames == 105
    assert evaluation.all_fields_accuracy >= 0.85
    assert evaluation.field_accuracy["time_of_day"] >= 0.95
    assert weights.stat().st_size < 5 * 2**20


def test_eval_prints_the_papers_columns_and_writes_predictions(
    small_dataset: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "predictions.jsonl"
    code = main(
        [
            "classifier",
            "eval",
            "--data",
            str(small_dataset),
            "--split",
            "val",
            "--predictions",
            str(out),
            "--json",
        ]
    )
    assert code == 0
    data = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert data["frames"] == 106
    assert set(data["field_accuracy"]) == {
        "road_surface",
        "weather",
        "time_of_day",
        "illumination_assistance",
    }
    assert 0.0 < data["mean_inference_s"] < 1.0
    # The shipped model (the default) on frames of a seed it was never trained on: 99.1 %
    # here.
    assert data["all_fields_accuracy"] >= 0.95
    lines = out.read_text().splitlines()
    assert len(lines) == 106
    assert set(json.loads(lines[0])) == {"image", "truth", "prediction", "confidence"}


def test_training_on_a_folder_without_frames_exits_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code = main(["classifier", "train", "--data", str(tmp_path), "--out", str(tmp_path / "w")])
    assert code == 2
    assert "train.jsonl" in capsys.readouterr().err
