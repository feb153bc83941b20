"""What the embedded classifier reads as the camera approaches a dry-to-snow change.

Run: ``python scripts/classifier_on_surface_changes.py`` (prints counts; about a minute).

For Town04 and Town03 (conditions N1) and Town04 (C1), a change from dry to snow at 30, 50
and 70 % of the route, six seeds each: the classifier's road-surface reading of the frame
taken at 100, 60, 40, 25, 15 and 8 m before the change, at it and 10 m past it.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import replace

from vlm_case.context.backends import ContextRequest
from vlm_case.context.backends.classifier import FRAME_SIZE, ClassifierBackend
from vlm_case.context.labels import RoadSurface
from vlm_case.scenarios.catalogue import paper_scenario
from vlm_case.sim.camera.feed import CameraFeed
from vlm_case.sim.route import load_route
from vlm_case.sim.surfaces import SurfaceProfile

OFFSETS_M = (-100.0, -60.0, -40.0, -25.0, -15.0, -8.0, 0.0, 10.0)
CASES = (("town04", "N1", 70.0), ("town03", "N1", 40.0), ("town04", "C1", 70.0))


def main() -> None:
    classifier = ClassifierBackend.load()
    for town, condition, speed_kph in CASES:
        route = load_route(town)
        counts: dict[float, Counter[str]] = {offset: Counter() for offset in OFFSETS_M}
        for share in (0.3, 0.5, 0.7):
            change_s = route.route_start_s_m + share * route.length_m
            profile = SurfaceProfile((0.0, change_s), (RoadSurface.DRY, RoadSurface.SNOW))
            scenario = replace(paper_scenario(town, condition, speed_kph), surfaces=profile)
            for seed in range(20, 26):
                feed = CameraFeed(scenario, route, FRAME_SIZE, seed)
                for offset in OFFSETS_M:
                    image = feed.frame(change_s + offset, 0.0, 0.0, None)
                    answer = classifier.infer(ContextRequest(0, 0.0, image, scenario.context))
                    label = "none" if answer.context is None else str(answer.context.road_surface)
                    counts[offset][label] += 1
                feed.close()
        print(f"{town} {condition}:")
        for offset, seen in counts.items():
            print(f"  {offset:+6.0f} m: {dict(seen)}")


if __name__ == "__main__":
    main()
