"""Benchmark: the transformers backend's time per frame, constrained vs free decoding.

Run: ``python benchmarks/bench_vlm.py --model PATH_OR_ID [--adapter DIR] [--data DIR]``
(prints figures; asserts nothing about time). Meant for a GPU and a real checkpoint; on a CPU
with the tests' tiny model it only shows that the paths run.

1. Load the model once (the load time is printed apart).
2. For each decoding mode read ``--frames`` frames (from ``--data``'s test split, else
   seeded random images of ``--size``); the first two are warm-up and not counted.
3. Print the median and p90 wall time per frame and the image tokens per frame; for free
   decoding also how many answers the parser rejected.
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from vlm_case.context.backends.config import Decoding, TransformersConfig
from vlm_case.context.backends.transformers_vlm import TransformersBackend
from vlm_case.dataset.records import load_split
from vlm_case.perception.evaluate import read_frame_image

WARM_UP = 2


def _frames(args: argparse.Namespace) -> list[np.ndarray]:
    if args.data is not None:
        return [read_frame_image(frame) for frame in load_split(args.data, "test")[: args.frames]]
    width, height = (int(side) for side in args.size.split("x"))
    rng = np.random.default_rng(0)
    return [rng.integers(0, 256, (height, width, 3), dtype=np.uint8) for _ in range(args.frames)]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", required=True)
    parser.add_argument("--adapter", default=None)
    parser.add_argument("--data", type=Path, default=None)
    parser.add_argument("--frames", type=int, default=22)
    parser.add_argument("--size", default="1280x720", help="random frames' WxH without --data")
    parser.add_argument("--max-pixels", type=int, default=1280 * 720)
    parser.add_argument("--device", default="auto")
    args = parser.parse_args()
    import torch

    frames = _frames(args)
    settings = TransformersConfig(
        model=args.model, adapter=args.adapter, device=args.device, max_pixels=args.max_pixels
    )
    start = time.perf_counter()
    backend = TransformersBackend(settings)
    load_s = time.perf_counter() - start
    device = next(backend.model.parameters()).device
    gpu = torch.cuda.get_device_name(device) if device.type == "cuda" else platform.processor()
    figures: dict[str, object] = {"model": args.model, "device": str(device), "hardware": gpu}
    figures["load_s"] = round(load_s, 2)
    tokens = int(backend.processor.encode(frames[0], backend.prompt)["mm_token_type_ids"].sum())
    figures["image_tokens_per_frame"] = tokens
    for decoding in Decoding:
        backend.config = replace(settings, decoding=decoding)
        times, rejected = [], 0
        for index, frame in enumerate(frames):
            start = time.perf_counter()
            context, _ = backend.predict(frame)
            if device.type == "cuda":
                torch.cuda.synchronize(device)
            if index >= WARM_UP:
                times.append(time.perf_counter() - start)
                rejected += context is None
        figures[decoding.value] = {
            "frames": len(times),
            "median_s": round(float(np.median(times)), 4),
            "p90_s": round(float(np.percentile(times, 90)), 4),
            "rejected": rejected,
        }
    print(json.dumps(figures, indent=2))


if __name__ == "__main__":
    main()
