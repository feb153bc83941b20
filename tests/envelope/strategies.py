"""Hypothesis strategies for envelope states, actions and parameters."""

from __future__ import annotations

from hypothesis import strategies as st

from vlm_case.envelope import Action, LaneState
from vlm_case.envelope.parameters import EnvelopeParameters


def floats(low: float, high: float) -> st.SearchStrategy[float]:
    """Finite floats in [low, high]."""
    return st.floats(low, high, allow_nan=False, allow_infinity=False, allow_subnormal=False)


friction_coeffs = floats(0.05, 1.0)
observabilities = floats(0.0, 1.0)
thetas = st.builds(EnvelopeParameters, friction_coeffs, observabilities)


@st.composite
def lane_states(draw: st.DrawFn, *, with_lead: bool = True) -> LaneState:
    """States on a 3.5 m lane, up to 40 m/s, gaps up to 300 m, curvature up to 1/50 m."""
    return LaneState(
        lateral_offset_m=draw(floats(-0.8, 0.8)),
        heading_error_rad=draw(floats(-0.3, 0.3)),
        speed_mps=draw(floats(0.0, 40.0)),
        gap_m=draw(floats(0.0, 300.0)) if with_lead else float("inf"),
        lead_speed_mps=draw(floats(0.0, 40.0)),
        lane_width_m=3.5,
        curvature_ahead_1pm=draw(st.one_of(st.just(0.0), floats(0.0, 0.02))),
    )


actions = st.builds(Action, floats(-8.0, 3.0), floats(-0.5, 0.5))
