"""Benchmark: envelope evaluations per second (NumPy batch, scalar, CasADi) and the filter.

Run: ``python benchmarks/bench_envelope.py`` (prints figures; asserts nothing about time).
"""

from __future__ import annotations

import json
import platform
import time
from collections.abc import Callable

import numpy as np

from vlm_case.envelope import Action, EnvelopeConfig, LaneState, evaluate_envelope, filter_action
from vlm_case.envelope.casadi_twin import INPUT_NAMES, envelope_function
from vlm_case.envelope.parameters import EnvelopeParameters


def _per_call_s(function: Callable[[], object], repeats: int) -> float:
    function()  # warm up
    start = time.perf_counter()
    for _ in range(repeats):
        function()
    return (time.perf_counter() - start) / repeats


def main() -> None:
    """Time each way of evaluating the envelope and print one JSON summary."""
    rng = np.random.default_rng(0)
    n = 100_000
    state = LaneState(
        lateral_offset_m=rng.uniform(-0.8, 0.8, n),
        heading_error_rad=rng.uniform(-0.3, 0.3, n),
        speed_mps=rng.uniform(0, 40, n),
        gap_m=rng.uniform(0, 300, n),
        lead_speed_mps=rng.uniform(0, 40, n),
        curvature_ahead_1pm=rng.uniform(0, 0.02, n),
    )
    action = Action(rng.uniform(-8, 3, n), rng.uniform(-0.5, 0.5, n))
    theta = (rng.uniform(0.05, 1, n), rng.uniform(0, 1, n))
    batch_s = _per_call_s(lambda: evaluate_envelope(state, action, theta), 5)

    one_state = LaneState(0.1, 0.02, 25.0, gap_m=80.0, lead_speed_mps=22.0)
    one_action = Action(-2.0, 0.01)
    one_theta = EnvelopeParameters(0.4, 0.5)
    scalar_s = _per_call_s(lambda: evaluate_envelope(one_state, one_action, one_theta), 2000)
    filter_s = _per_call_s(lambda: filter_action(one_state, Action(1.0, 0.03), one_theta), 2000)

    twin = envelope_function(EnvelopeConfig())
    inputs = [0.1, 0.02, 25.0, 80.0, 22.0, 3.5, 0.0, -2.0, 0.01, 0.4, 0.5]
    assert len(inputs) == len(INPUT_NAMES)
    casadi_s = _per_call_s(lambda: twin(*inputs), 2000)

    figures = {
        "machine": f"{platform.machine()} {platform.processor() or ''}".strip(),
        "numpy_batch_states_per_s": n / batch_s,
        "numpy_scalar_call_us": scalar_s * 1e6,
        "safety_filter_call_us": filter_s * 1e6,
        "casadi_twin_call_us": casadi_s * 1e6,
    }
    print(f"NumPy batch of {n} states: {batch_s * 1e3:.1f} ms ({n / batch_s:,.0f} states/s)")
    print(f"NumPy one state:           {scalar_s * 1e6:.1f} us per call")
    print(f"Safety filter, one action: {filter_s * 1e6:.1f} us per call")
    print(f"CasADi twin, one state:    {casadi_s * 1e6:.1f} us per call")
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
