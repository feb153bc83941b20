"""Benchmark: front-camera frame time per condition at 1280x720 and 320x180, one core.

Run: ``python benchmarks/bench_render.py`` (prints median and p95 per condition). Mesa's
llvmpipe runs with LP_NUM_THREADS=1 (the renderer's default) unless the environment says
otherwise; the figure includes building the frame's geometry and reading the image back.
"""

from __future__ import annotations

import os
import platform
import time

import numpy as np

from vlm_case.scenarios.paper import CONDITIONS
from vlm_case.sim.camera.appearance import appearance_for
from vlm_case.sim.camera.renderer import Renderer
from vlm_case.sim.camera.scene import TOWN_LAYOUTS
from vlm_case.sim.route import load_route

REPEATS = 15


def main() -> None:
    route = load_route("town04")
    layout = TOWN_LAYOUTS["town04"]
    s_m = route.route_start_s_m + 120.0
    print(
        f"{platform.machine()} {platform.processor()}, LP_NUM_THREADS="
        f"{os.environ.get('LP_NUM_THREADS', '1 (default)')}"
    )
    for width, height in ((1280, 720), (320, 180)):
        with Renderer(width, height) as renderer:
            worst = 0.0
            for condition_id, conditions in ((c.condition_id, c.look) for c in CONDITIONS.values()):
                times = []
                for seed in range(REPEATS + 1):
                    appearance = appearance_for(conditions, np.random.default_rng(seed))
                    lead = s_m + 35.0 if condition_id[0] in "LC" else None
                    start = time.perf_counter()
                    renderer.render(route, s_m, appearance, lead_s_m=lead, layout=layout, seed=seed)
                    times.append(time.perf_counter() - start)
                ms = 1e3 * np.array(times[1:])  # the first compiles the condition's shaders
                worst = max(worst, float(np.median(ms)))
                print(
                    f"{width}x{height} {condition_id}: median {np.median(ms):6.1f} ms, "
                    f"p95 {np.percentile(ms, 95):6.1f} ms"
                )
            print(f"{width}x{height}: worst condition median {worst:.1f} ms")


if __name__ == "__main__":
    main()
