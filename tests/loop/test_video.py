"""Videos of a run: MP4 through ffmpeg, GIF without it, frames re-rendered from the log."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from vlm_case.envelope.config import EnvelopeConfig
from vlm_case.episode.compose import run_episode
from vlm_case.episode.video import envelope_margins, find_ffmpeg, write_video
from vlm_case.scenarios.catalogue import paper_scenario
from vlm_case.sim.camera.renderer import Renderer
from vlm_case.sim.route import load_route
from vlm_case.validation import InvalidInputError

ROUTE = load_route("town03")


@pytest.fixture(scope="module")
def short_run() -> tuple[dict[str, np.ndarray], dict[str, object]]:
    scenario = paper_scenario("town03", "C2", 40.0)
    result = run_episode(scenario, route=ROUTE)
    log = {name: values[:60] for name, values in result.log.items()}  # 3 s
    return log, result.summary()


def test_a_gif_has_one_frame_per_tenth_of_a_second(
    renderer: Renderer, short_run: tuple[dict[str, np.ndarray], dict[str, object]], tmp_path: Path
) -> None:
    del renderer  # only here to skip where no OpenGL context can be made
    log, summary = short_run
    out = write_video(ROUTE, log, summary, tmp_path / "run.gif", size=(160, 90))
    with Image.open(out) as image:
        assert image.size == (160 + 90, 90)  # camera beside a square bird's-eye view
        assert getattr(image, "n_frames", 1) == 30


@pytest.mark.skipif(find_ffmpeg() is None, reason="no ffmpeg (the video extra brings one)")
def test_an_mp4_is_written_with_ffmpeg(
    renderer: Renderer, short_run: tuple[dict[str, np.ndarray], dict[str, object]], tmp_path: Path
) -> None:
    del renderer
    log, summary = short_run
    out = write_video(ROUTE, log, summary, tmp_path / "run.mp4", size=(160, 90))
    assert out.stat().st_size > 1000
    assert out.read_bytes()[4:8] == b"ftyp"  # an ISO media file


def test_other_video_formats_are_refused(
    short_run: tuple[dict[str, np.ndarray], dict[str, object]], tmp_path: Path
) -> None:
    log, summary = short_run
    with pytest.raises(InvalidInputError, match=r"\.mp4 or \.gif"):
        write_video(ROUTE, log, summary, tmp_path / "run.avi", size=(160, 90))


def test_the_gap_margin_is_the_gap_less_d_lon(
    short_run: tuple[dict[str, np.ndarray], dict[str, object]],
) -> None:
    log, _ = short_run
    margins = envelope_margins(log, EnvelopeConfig())
    assert np.all(margins["d_lon_m"] > EnvelopeConfig().standstill_gap_m - 1e-9)
    assert np.allclose(margins["gap_margin_m"], log["gap_m"] - margins["d_lon_m"])
