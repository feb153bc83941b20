"""``vlm-case render`` writes the frame and reports its labels; bad requests exit 2."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from PIL import Image

from vlm_case.cli.main import main
from vlm_case.sim.camera.renderer import Renderer


def test_render_writes_a_png_of_the_requested_size(
    renderer: Renderer, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    del renderer  # only here to skip where no OpenGL context can be made
    out = tmp_path / "frame.png"
    code = main(
        [
            "render",
            "--town",
            "town04",
            "--scenario",
            "C2",
            "--s-m",
            "120",
            "--size",
            "160x90",
            "--out",
            str(out),
            "--json",
        ]
    )
    assert code == 0
    report = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert report["labels"] == {
        "road_surface": "wet",
        "weather": "heavy_rain",
        "time_of_day": "night",
        "illumination_assistance": "partial",
    }
    with Image.open(out) as image:
        assert image.size == (160, 90)


def test_render_takes_carla_style_conditions(
    renderer: Renderer, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    del renderer
    conditions = tmp_path / "conditions.yaml"
    conditions.write_text("preset: ClearNight\nstreetlights: true\nsnow: true\n")
    out = tmp_path / "frame.png"
    arguments = ["render", "--conditions", str(conditions), "--size", "96x54", "--out", str(out)]
    assert main([*arguments, "--json"]) == 0
    report = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert report["labels"]["road_surface"] == "snow"
    assert report["labels"]["illumination_assistance"] == "strong"
    assert report["conditions"]["sun_altitude_angle"] == -90.0
    conditions.write_text("fog: 1\n")
    assert main([*arguments, "--overwrite"]) == 2
    assert "unknown key(s) fog" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("arguments", "message"),
    [
        (["--scenario", "X9"], "unknown condition"),
        (["--town", "town99"], "--town"),
        (["--s-m", "5000"], "--s-m"),
        (["--lead-gap-m", "-3"], "--lead-gap-m"),
    ],
)
def test_bad_render_requests_exit_2(
    arguments: list[str], message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code = main(["render", *arguments, "--size", "64x36", "--out", str(tmp_path / "x.png")])
    assert code == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "x.png").exists()
