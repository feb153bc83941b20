"""Rendering a dataset: files, labels, resumption, refusal of a mismatched folder, the CLI."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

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


def _truncate(path: Path) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


def test_resume_rerenders_every_image_that_does_not_decode_to_the_planned_size(
    renderer: Renderer, tmp_path: Path
) -> None:
    del renderer
    out = tmp_path / "data"
    render_dataset(out, 12, (64, 36), seed=4, workers=1, progress=None)
    images = sorted(out.glob("images/*.png"))
    images[0].write_bytes(b"")  # zero bytes
    _truncate(images[1])  # cut short
    Image.new("RGB", (32, 18)).save(images[2])  # wrong size
    stale = out / "images" / ".000005.4242.png"  # a killed render's temporary file
    stale.write_bytes(b"partial")
    resumed = render_dataset(out, 12, (64, 36), seed=4, workers=1, progress=None)
    assert resumed.rendered == 3
    for path in images:
        with Image.open(path) as image:
            image.load()
            assert image.size == (64, 36)
    assert not stale.exists()


def test_a_foreign_folder_is_never_adopted(tmp_path: Path) -> None:
    foreign = tmp_path / "theirs"
    (foreign / "images").mkdir(parents=True)
    Image.new("RGB", (64, 36)).save(foreign / "images" / "000000.png")
    (foreign / "train.jsonl").write_text('{"image": "images/000000.png"}\n')
    with pytest.raises(InvalidInputError, match=r"has no dataset\.json"):
        render_dataset(foreign, 4, (64, 36), seed=0, workers=1, progress=None)
    assert (foreign / "train.jsonl").read_text() == '{"image": "images/000000.png"}\n'
    assert not (foreign / "dataset.json").exists()
    (tmp_path / "file").write_text("x")
    with pytest.raises(InvalidInputError, match="not a folder"):
        render_dataset(tmp_path / "file", 4, (64, 36), seed=0, workers=1, progress=None)


@pytest.fixture(scope="module")
def checked_dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    try:
        Renderer(16, 16).close()
    except RendererUnavailableError as error:
        pytest.skip(f"no headless OpenGL here: {error}")
    out = tmp_path_factory.mktemp("check") / "data"
    render_dataset(out, 12, (64, 36), seed=5, workers=1, progress=None)
    return out


def _copy(source: Path, target: Path) -> Path:
    import shutil

    shutil.copytree(source, target)
    return target


def _first_image(folder: Path) -> Path:
    return sorted(folder.glob("images/*.png"))[0]


@pytest.mark.parametrize(
    ("damage", "fragment"),
    [
        (lambda d: _first_image(d).write_bytes(b""), "empty file"),
        (lambda d: _truncate(_first_image(d)), "does not decode"),
        (lambda d: Image.new("RGB", (32, 18)).save(_first_image(d)), "32x18, not 64x36"),
        (lambda d: (d / "val.jsonl").write_text(""), "val.jsonl: holds no records"),
        (lambda d: (d / "dataset.json").write_text("{not json"), "unreadable manifest"),
        (lambda d: (d / "dataset.json").write_text('{"format": "other"}'), "not a vlm-case"),
        (
            lambda d: (d / "test.jsonl").write_text(
                (d / "test.jsonl").read_text() + (d / "train.jsonl").read_text().splitlines()[0]
            ),
            "listed in train and again in test",
        ),
    ],
)
def test_check_finds_every_broken_dataset(
    checked_dataset: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    damage: Any,
    fragment: str,
) -> None:
    folder = _copy(checked_dataset, tmp_path / "copy")
    assert main(["dataset", "check", str(folder)]) == 0
    capsys.readouterr()
    damage(folder)
    assert main(["dataset", "check", str(folder)]) == 2
    err = capsys.readouterr().err
    assert fragment in err
    assert len(err.strip().splitlines()) == 1


def test_workers_exit_when_the_main_process_is_killed(renderer: Renderer, tmp_path: Path) -> None:
    del renderer
    code = (
        "import sys\n"
        "from vlm_case.dataset.render import render_dataset\n"
        "render_dataset(sys.argv[1], 400, (320, 180), seed=0, workers=2, progress=sys.stderr)\n"
    )
    with subprocess.Popen(
        [sys.executable, "-c", code, str(tmp_path / "data")], stderr=subprocess.PIPE, text=True
    ) as main_process:
        assert main_process.stderr is not None
        main_process.stderr.readline()  # the first progress line: the workers are rendering
        children = _children(main_process.pid)
        assert len(children) >= 2
        main_process.send_signal(signal.SIGKILL)
        main_process.wait(timeout=30)
    deadline = time.monotonic() + 20.0
    while any(_alive(pid) for pid in children) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not [pid for pid in children if _alive(pid)]


def _children(pid: int) -> list[int]:
    found: list[int] = []
    for task in Path(f"/proc/{pid}/task").iterdir():
        found += [int(child) for child in (task / "children").read_text().split()]
    return found


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except FileNotFoundError:
        return False
    return state != "Z"
