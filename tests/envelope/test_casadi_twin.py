"""The CasADi twin agrees with the NumPy envelope to 1e-9 on random states."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from vlm_case.envelope import Action, EnvelopeConfig, EnvelopeTerms, LaneState, evaluate_envelope
from vlm_case.envelope.casadi_twin import INPUT_NAMES, envelope_function
from vlm_case.envelope.config import SmoothingConfig

SAMPLES = 2000


def _random_inputs(seed: int) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    return {
        "lateral_offset_m": rng.uniform(-1.2, 1.2, SAMPLES),
        "heading_error_rad": rng.uniform(-0.5, 0.5, SAMPLES),
        "speed_mps": rng.uniform(0.0, 45.0, SAMPLES),
        "gap_m": rng.uniform(0.0, 400.0, SAMPLES),
        "lead_speed_mps": rng.uniform(0.0, 45.0, SAMPLES),
        "lane_width_m": rng.uniform(2.8, 4.0, SAMPLES),
        "curvature_ahead_1pm": rng.uniform(0.0, 0.03, SAMPLES) * (rng.random(SAMPLES) < 0.7),
        "accel_mps2": rng.uniform(-9.0, 3.5, SAMPLES),
        "steer_rad": rng.uniform(-0.5, 0.5, SAMPLES),
        "friction_coeff": rng.uniform(0.02, 1.0, SAMPLES),
        "observability": np.where(rng.random(SAMPLES) < 0.1, 1.0, rng.uniform(0, 1, SAMPLES)),
    }


@pytest.mark.parametrize(
    "config",
    [
        EnvelopeConfig(),
        EnvelopeConfig(friction_margin=1.0, limit_braking_to_lead=False),
        EnvelopeConfig(smoothing=SmoothingConfig(speed_mps=0.5, trig=0.02, accel_mps2=0.1)),
    ],
    ids=["default", "paper-literal", "smoothed"],
)
def test_twin_matches_numpy_on_random_states(config: EnvelopeConfig) -> None:
    inputs = _random_inputs(seed=11)
    function = envelope_function(config).map(SAMPLES)
    outputs = function(*(inputs[name].reshape(1, -1) for name in INPUT_NAMES))
    twin = dict(zip(EnvelopeTerms.names(), outputs, strict=True))
    state = LaneState(
        **{name: inputs[name] for name in INPUT_NAMES if name in LaneState.__dataclass_fields__}
    )
    action = Action(inputs["accel_mps2"], inputs["steer_rad"])
    reference = evaluate_envelope(
        state, action, (inputs["friction_coeff"], inputs["observability"]), config
    )
    for name in EnvelopeTerms.names():
        got = np.asarray(twin[name]).ravel()
        want = np.asarray(getattr(reference, name))
        np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9, err_msg=name)


def test_twin_is_differentiable_where_the_mpc_needs_it() -> None:
    config = EnvelopeConfig(smoothing=SmoothingConfig(speed_mps=0.5, trig=0.02, accel_mps2=0.1))
    function = envelope_function(config)
    symbols = [ca.SX.sym(name) for name in INPUT_NAMES]
    outputs = function(*symbols)
    margin = outputs[EnvelopeTerms.names().index("lat_margin_left_m")]
    gradient = ca.Function(
        "g", symbols, [ca.gradient(margin, symbols[INPUT_NAMES.index("accel_mps2")])]
    )
    value = float(gradient(0.0, 0.02, 20.0, 50.0, 20.0, 3.5, 0.0, -2.0, 0.0, 0.4, 1.0))
    assert np.isfinite(value)
    assert value > 0.0  # less braking (larger a when a < 0) widens the lateral margin
