"""The context-adaptive safety envelope U_safe = U_fric ∩ U_lon ∩ U_lat (paper Section 3.3).

Pure, vectorised NumPy functions (one module per set), the combined evaluation with
membership and signed margins, a CasADi twin for the MPC (``vlm_case.envelope.casadi_twin``,
imported on demand), the RSS proper response used to check the guarantee, and a safety filter
that pairs the envelope with any controller.
"""

from vlm_case.envelope.config import EnvelopeConfig, SmoothingConfig
from vlm_case.envelope.envelope import (
    DEFAULT_LANE_WIDTH_M,
    MEMBERSHIP_TOL,
    Action,
    EnvelopeEvaluation,
    EnvelopeTerms,
    LaneState,
    envelope_terms,
    evaluate_envelope,
)
from vlm_case.envelope.proper_response import (
    LateralResponse,
    LongitudinalResponse,
    lateral_proper_response,
    longitudinal_proper_response,
)
from vlm_case.envelope.safety_filter import FilterResult, filter_action

__all__ = [
    "DEFAULT_LANE_WIDTH_M",
    "MEMBERSHIP_TOL",
    "Action",
    "EnvelopeConfig",
    "EnvelopeEvaluation",
    "EnvelopeTerms",
    "FilterResult",
    "LaneState",
    "LateralResponse",
    "LongitudinalResponse",
    "SmoothingConfig",
    "envelope_terms",
    "evaluate_envelope",
    "filter_action",
    "lateral_proper_response",
    "longitudinal_proper_response",
]
