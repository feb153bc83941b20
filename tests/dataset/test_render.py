"""Rendering a dataset: files, labels, resumption, refusal of a mismatched folder, the CLI."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from PIL import Image

from vlm_case.cli.main import main
from vlm_case.dataset.plan import plan_dataset
from vlm_case.dataset.records import load_split
from vlm_case.dataset.render import render_dataset
from vlm_case.sim.camera.renderer import Renderer, RendererUnavailableError
from vlm_case.validation import InvalidInputError


def test_a_small_dataset_renders_resumes_and_loads(renderer: Renderer, tmp_path: Path) -> None:
    del renderer  # only here to skip where no OpenGL context can be made
    out = tmp_path / "data"
    summary = render_dataset(out, 24, (96, 54), seed=2, workers=2, progress=None)
    assert (summary.rendered, summary.skipped) == (24, 0)
    assert summary.split_counts == {"train": 19, "val": 3, "test": 2}
    plan = {frame.image_name: frame for frame in plan_dataset(24, seed=2)}
    loaded = [frame for split in ("train", "val", "test") for frame in load_split(out, split)]
    assert len(loaded) == 24
    for frame in loaded:
        planned = plan[str(frame.image_path.relative_to(out))]
        assert frame.context == planned.context
        with Image.open(frame.image_path) as image:
            assert image.size == (96, 54)
    # Interrupted: two images lost. A rerun renders exactly those and rewrites the labels.
    lost = sorted(out.glob("images/*.png"))[:2]
    before = {path: path.stat().st_mtime_ns for path in out.glob("images/*.png")}
    for path in lost:
        path.unlink()
    resumed = render_dataset(out, 24, (96, 54), seed=2, workers=1, progress=None)
    assert (resumed.rendered, resumed.skipped) == (2, 22)
    for path, stamp in before.items():
        if path not in lost:
            assert path.stat().st_mtime_ns == stamp
    assert all(path.exists() for path in lost)
    assert not list(out.glob("images/.*"))  # no temporary files left behind
    with pytest.raises(InvalidInputError, match="seed"):
        render_dataset(out, 24, (96, 54), seed=3, workers=1, progress=None)


def test_the_dataset_commands(
    renderer: Renderer, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    del renderer
    out = tmp_path / "cli"
    arguments = ["dataset", "render", "--n", "8", "--size", "64x36", "--out", str(out)]
    assert main([*arguments, "--workers", "1", "--quiet", "--json"]) == 0
    report = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert report["frames"] == 8
    assert report["splits"]["train"] == 6
    assert main(["dataset", "check", str(out), "--json"]) == 0
    checked = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert sum(checked["splits"].values()) == 8
    next(out.glob("images/*.png")).unlink()
    assert main(["dataset", "check", str(out)]) == 2
    assert "missing" in capsys.readouterr().err
    assert main(["dataset", "render", "--n", "0", "--out", str(out)]) == 2


def test_without_an_opengl_context_nothing_is_written(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    import moderngl

    def refuse(**_: object) -> None:
        raise Exception("eglGetDisplay failed")  # what moderngl raises

    monkeypatch.setattr(moderngl, "create_standalone_context", refuse)
    with pytest.raises(RendererUnavailableError, match="libegl1"):
        render_dataset(tmp_path / "data", 4, (32, 18), seed=0, workers=1, progress=None)
    assert not (tmp_path / "data").exists()
