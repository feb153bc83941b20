"""The MPC always returns: inside its validated domain it solves, outside it falls back.

Fuzzing the controller with random, unrelated consecutive states found fatrop solves that
never returned (non-finite data; |e_psi| 1.35 rad in a 0.9 1/m curve at 11 m/s, from a warm
start). The fuzz below runs in a child process with a deadline, so a hang fails the test
instead of stalling the suite.
"""

from __future__ import annotations

import math
import subprocess
import sys
import time
from dataclasses import replace

import numpy as np
import pytest

from vlm_case.context.in_force import ContextInForce, ContextStatus
from vlm_case.control.base import Observation
from vlm_case.control.mpc.domain import DOMAIN
from vlm_case.control.mpc.variants import make_mpc
from vlm_case.envelope.parameters import EnvelopeParameters
from vlm_case.scenarios.paper import get_condition

PREVIEW_M = np.arange(0.0, 151.0, 5.0)


def random_observation(rng: np.random.Generator) -> Observation:
    """A state anywhere in the validated domain (log-uniform speeds and curvatures)."""
    curvature = rng.uniform(-1, 1, PREVIEW_M.size) * DOMAIN.max_curvature_1pm
    curvature *= 10 ** rng.uniform(-4, 0) * rng.integers(2)
    return Observation(
        time_s=0.0,
        s_m=100.0,
        lateral_offset_m=rng.uniform(-3.0, 3.0),
        heading_error_rad=rng.uniform(-0.6, 0.6),
        speed_mps=60.0 * 10 ** rng.uniform(-5, 0),
        accel_mps2=rng.uniform(-10.0, 4.0),
        steer_rad=rng.uniform(-0.5, 0.5),
        x_m=0.0,
        y_m=0.0,
        yaw_rad=0.0,
        lane_width_m=rng.uniform(2.0, 6.0),
        preview_s_m=100.0 + PREVIEW_M,
        preview_curvature_1pm=curvature,
        target_speed_mps=60.0 * 10 ** rng.uniform(-3, 0),
        lead_valid=bool(rng.integers(2)),
        gap_m=10 ** rng.uniform(-1, 3),
        lead_speed_mps=60.0 * 10 ** rng.uniform(-4, 0),
        context=ContextInForce(get_condition("N1").context, 0.0, ContextStatus.CURRENT),
    )


def fuzz(seed: int, steps: int) -> float:
    """Drive CASE-MPC and Base MPC through random states; the slowest decision (s)."""
    rng = np.random.default_rng(seed)
    controllers = [make_mpc("case-mpc"), make_mpc("base-mpc")]
    slowest = 0.0
    for _ in range(steps):
        controller = controllers[int(rng.integers(2))]
        if rng.random() < 0.3:
            controller.reset()
        theta = EnvelopeParameters(rng.uniform(0.05, 1.0), rng.uniform(0.0, 1.0))
        start = time.perf_counter()
        output = controller.act(random_observation(rng), theta)
        slowest = max(slowest, time.perf_counter() - start)
        assert math.isfinite(output.accel_mps2)
        assert math.isfinite(output.steer_rad)
        assert -8.0 - 1e-9 <= output.accel_mps2 <= 3.0 + 1e-9
        assert abs(output.steer_rad) <= 0.5 + 1e-9
    return slowest


def test_random_states_in_the_domain_always_get_an_answer() -> None:
    code = "from tests.control.test_mpc_domain import fuzz; print(fuzz(7, 600))"
    completed = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=300, check=False
    )
    assert completed.returncode == 0, completed.stderr[-2000:]


def _observation(**changes: object) -> Observation:
    base = random_observation(np.random.default_rng(0))
    calm = replace(
        base,
        lateral_offset_m=0.0,
        heading_error_rad=0.0,
        speed_mps=11.0,
        lane_width_m=3.5,
        preview_curvature_1pm=np.zeros_like(PREVIEW_M),
    )
    return replace(calm, **changes)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("changes", "fragment"),
    [
        ({"heading_error_rad": 1.35}, "heading error 1.35 rad is outside"),
        ({"preview_curvature_1pm": np.full(PREVIEW_M.size, 0.9)}, "curvature 0.9 1/m"),
        ({"preview_curvature_1pm": np.full(PREVIEW_M.size, 1e6)}, "curvature 1e+06 1/m"),
        ({"preview_curvature_1pm": np.full(PREVIEW_M.size, math.nan)}, "not finite"),
        ({"speed_mps": 1e9}, "speed 1e+09 m/s"),
        ({"target_speed_mps": 2.8e8}, "reference speed 2.8e+08 m/s"),
        ({"lane_width_m": -1.0}, "lane width is not positive"),
    ],
)
def test_outside_the_domain_the_fallback_answers_at_once(
    changes: dict[str, object], fragment: str
) -> None:
    controller = make_mpc("case-mpc")
    output = controller.act(_observation(**changes), EnvelopeParameters(0.34, 0.12))
    assert output.diagnostics.fallback
    assert fragment in output.diagnostics.reason
    assert output.diagnostics.iterations == 0  # no solver was called
    assert math.isfinite(output.accel_mps2)
    assert output.accel_mps2 <= 0.0  # it brakes
