"""A video of a run: the front camera with the context, theta and envelope margins overlaid,
beside a bird's-eye view of the road, the ego and the lead.

Frames are re-rendered from the stored log (pose, lead, theta), so a video can be made for any
run after the fact. MP4 through ffmpeg (the system's, or the ``video`` extra's
``imageio-ffmpeg``); a GIF through Pillow when there is no ffmpeg.
"""

from __future__ import annotations

import math
import shutil
import subprocess
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from PIL import Image, ImageDraw, ImageFont

from vlm_case.envelope.config import EnvelopeConfig
from vlm_case.envelope.envelope import Action, LaneState, evaluate_envelope
from vlm_case.scenarios.paper import get_condition
from vlm_case.sim.camera.appearance import appearance_for
from vlm_case.sim.camera.renderer import Renderer
from vlm_case.sim.camera.scene import TOWN_LAYOUTS, SceneLayout
from vlm_case.sim.route import Route
from vlm_case.validation import InvalidInputError

FloatArray = NDArray[np.float64]
BIRD_VIEW_M = 40.0
"""Half the side of the bird's-eye view."""


def find_ffmpeg() -> str | None:
    """An ffmpeg executable: on PATH, else imageio-ffmpeg's, else None."""
    found = shutil.which("ffmpeg")
    if found:
        return found
    try:
        import imageio_ffmpeg
    except ImportError:
        return None
    return str(imageio_ffmpeg.get_ffmpeg_exe())


def theta_shown(log: dict[str, FloatArray]) -> tuple[FloatArray, FloatArray]:
    """The theta the controller used, where it used one; the context's elsewhere."""
    used = np.isfinite(log["mu_used"])
    return (
        np.where(used, log["mu_used"], log["mu_loop"]),
        np.where(used, log["o_f_used"], log["o_f_context"]),
    )


def envelope_margins(log: dict[str, FloatArray], envelope: EnvelopeConfig) -> dict[str, FloatArray]:
    """d_lon and the gap margin at every logged step (NumPy envelope on the logged state)."""
    gap = np.where(np.isfinite(log["gap_m"]), log["gap_m"], np.inf)
    lead_speed = np.where(np.isfinite(log["lead_speed_mps"]), log["lead_speed_mps"], 0.0)
    state = LaneState(
        lateral_offset_m=log["lateral_offset_m"],
        heading_error_rad=log["heading_error_rad"],
        speed_mps=np.maximum(log["speed_mps"], 0.0),
        gap_m=gap,
        lead_speed_mps=lead_speed,
        lane_width_m=log["lane_width_m"],
        curvature_ahead_1pm=np.zeros_like(gap),
    )
    action = Action(log["accel_applied_mps2"], log["steer_applied_rad"])
    evaluation = evaluate_envelope(state, action, theta_shown(log), envelope)
    d_lon = np.asarray(evaluation.d_lon_m, dtype=np.float64)
    return {"d_lon_m": d_lon, "gap_margin_m": gap - d_lon}


def _bird_view(
    route: Route, log: dict[str, FloatArray], i: int, size_px: int, layout: SceneLayout
) -> Image.Image:
    image = Image.new("RGB", (size_px, size_px), (34, 40, 32))
    draw = ImageDraw.Draw(image)
    s0 = float(log["s_m"][i])
    x0, y0, yaw = float(log["x_m"][i]), float(log["y_m"][i]), float(log["yaw_rad"][i])
    scale = size_px / (2 * BIRD_VIEW_M)
    c, s = math.cos(yaw - math.pi / 2), math.sin(yaw - math.pi / 2)

    def pixel(x: FloatArray, y: FloatArray) -> list[tuple[float, float]]:
        dx, dy = x - x0, y - y0
        right, ahead = c * dx + s * dy, -s * dx + c * dy  # ego heading points up
        u = size_px / 2 + scale * right
        v = size_px * 0.7 - scale * ahead
        return list(zip(u.tolist(), v.tolist(), strict=True))

    along = np.linspace(
        max(s0 - BIRD_VIEW_M, float(route.s_m[0])), min(s0 + 1.5 * BIRD_VIEW_M, route.end_s_m), 80
    )
    x, y = route.position_at(along)
    heading = route.heading_at(along)
    nx, ny = -np.sin(heading), np.cos(heading)
    width = float(route.lane_width_at(s0))
    right_edge, left_edge = layout.road_edges_m(width)
    road = pixel(x + right_edge * nx, y + right_edge * ny)
    road += pixel(x + left_edge * nx, y + left_edge * ny)[::-1]
    draw.polygon(road, fill=(70, 70, 72))
    for offset in (-width / 2, width / 2):
        draw.line(pixel(x + offset * nx, y + offset * ny), fill=(235, 235, 235), width=2)

    def car(cx: float, cy: float, heading_rad: float, colour: tuple[int, int, int]) -> None:
        ch, sh = math.cos(heading_rad), math.sin(heading_rad)
        corners = [(2.35, 0.95), (2.35, -0.95), (-2.35, -0.95), (-2.35, 0.95)]
        xs = np.array([cx + a * ch - b * sh for a, b in corners])
        ys = np.array([cy + a * sh + b * ch for a, b in corners])
        draw.polygon(pixel(xs, ys), fill=colour)

    if math.isfinite(float(log["lead_s_m"][i])):
        lead_s = float(log["lead_s_m"][i])
        lx, ly = route.position_at(lead_s)
        car(float(lx), float(ly), float(route.heading_at(lead_s)), (220, 60, 50))
    car(x0, y0, yaw, (40, 150, 255))
    return image


def _frames(
    route: Route,
    log: dict[str, FloatArray],
    summary: dict[str, Any],
    envelope: EnvelopeConfig,
    size: tuple[int, int],
    every: int,
    seed: int,
) -> Iterator[NDArray[np.uint8]]:
    condition_id = str(summary["condition"])
    context = get_condition(condition_id).context
    town = str(summary.get("town", ""))
    layout = TOWN_LAYOUTS.get(town, SceneLayout())
    appearance = appearance_for(get_condition(condition_id).look, np.random.default_rng(seed))
    margins = envelope_margins(log, envelope)
    mu_shown, o_f_shown = theta_shown(log)
    width, height = size
    font = ImageFont.load_default(size=max(10, height // 26))
    labels = " / ".join(context.to_json_dict().values())
    with Renderer(width, height) as renderer:
        for i in range(0, len(log["time_s"]), every):
            lead_s = float(log["lead_s_m"][i])
            frame = renderer.render(
                route,
                float(log["s_m"][i]),
                appearance,
                lateral_offset_m=float(log["lateral_offset_m"][i]),
                heading_error_rad=float(log["heading_error_rad"][i]),
                lead_s_m=lead_s if math.isfinite(lead_s) else None,
                layout=layout,
                seed=seed,
            )
            camera = Image.fromarray(frame.image)
            draw = ImageDraw.Draw(camera, "RGBA")
            gap = float(log["gap_m"][i])
            lines = [
                f"{summary.get('controller', '')}  {condition_id}: {labels}",
                f"theta: mu {mu_shown[i]:.2f}  o_f {o_f_shown[i]:.2f}",
                f"t {log['time_s'][i]:5.1f} s  v {3.6 * log['speed_mps'][i]:5.1f} km/h",
                f"friction use {log['friction_usage'][i]:.2f}  "
                f"lane clearance {log['footprint_clearance_m'][i]:.2f} m",
            ]
            if math.isfinite(gap):
                lines.append(
                    f"gap {gap:.1f} m  d_lon {margins['d_lon_m'][i]:.1f} m  "
                    f"margin {margins['gap_margin_m'][i]:+.1f} m"
                )
            line_height = font.size + 4 if hasattr(font, "size") else 14
            draw.rectangle((0, 0, width, 6 + line_height * len(lines)), fill=(0, 0, 0, 130))
            for row, text in enumerate(lines):
                draw.text((8, 4 + row * line_height), text, fill=(255, 255, 255), font=font)
            panel = Image.new("RGB", (width + height, height))
            panel.paste(camera, (0, 0))
            panel.paste(_bird_view(route, log, i, height, layout), (width, 0))
            yield np.asarray(panel)


def write_video(
    route: Route,
    log: dict[str, FloatArray],
    summary: dict[str, Any],
    out: Path,
    envelope: EnvelopeConfig | None = None,
    size: tuple[int, int] = (640, 360),
    fps: float = 10.0,
    seed: int = 0,
) -> Path:
    """Write the run's video to ``out`` (.mp4 needs ffmpeg; .gif always works)."""
    envelope = envelope if envelope is not None else EnvelopeConfig()
    step_s = float(np.median(np.diff(log["time_s"]))) if len(log["time_s"]) > 1 else 0.05
    every = max(1, round(1.0 / (fps * step_s)))
    frames = _frames(route, log, summary, envelope, size, every, seed)
    out.parent.mkdir(parents=True, exist_ok=True)
    suffix = out.suffix.lower()
    if suffix == ".gif":
        images = [Image.fromarray(frame) for frame in frames]
        images[0].save(
            out, save_all=True, append_images=images[1:], duration=round(1000 / fps), loop=0
        )
        return out
    if suffix != ".mp4":
        raise InvalidInputError(f"{out}: the video must end in .mp4 or .gif")
    ffmpeg = find_ffmpeg()
    if ffmpeg is None:
        raise InvalidInputError("no ffmpeg for an MP4 (install vlm-case[video]); ask for a .gif")
    width, height = size[0] + size[1], size[1]
    command = [
        ffmpeg, "-y", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "rgb24",
        "-s", f"{width}x{height}", "-r", f"{fps:g}", "-i", "-",
        "-c:v", "libx264", "-pix_fmt", "yuv420p", "-preset", "veryfast", str(out),
    ]  # fmt: skip
    with subprocess.Popen(command, stdin=subprocess.PIPE) as process:
        assert process.stdin is not None
        for frame in frames:
            process.stdin.write(frame.tobytes())
        process.stdin.close()
        if process.wait() != 0:
            raise InvalidInputError(f"ffmpeg failed writing {out}")
    return out
