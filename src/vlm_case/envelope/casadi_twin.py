"""The CasADi twin of the envelope: the same :func:`envelope_terms`, on CasADi symbols.

The MPC builds its envelope rows by calling :func:`envelope_terms` with :data:`CASADI` on
its decision variables; :func:`envelope_function` wraps the same expressions in a
``casadi.Function`` (inputs and outputs named), which the tests compare with the NumPy
evaluation on random states.
"""

from __future__ import annotations

import casadi as ca

from vlm_case.casadi_ops import CASADI
from vlm_case.envelope.config import EnvelopeConfig
from vlm_case.envelope.envelope import EnvelopeTerms, envelope_terms

INPUT_NAMES: tuple[str, ...] = (
    "lateral_offset_m",
    "heading_error_rad",
    "speed_mps",
    "gap_m",
    "lead_speed_mps",
    "lane_width_m",
    "curvature_ahead_1pm",
    "accel_mps2",
    "steer_rad",
    "friction_coeff",
    "observability",
)
"""Inputs of :func:`envelope_function`, in order (all scalars)."""


def envelope_function(config: EnvelopeConfig | None = None) -> ca.Function:
    """A ``casadi.Function`` mapping the scalar inputs :data:`INPUT_NAMES` to every term.

    Args:
        config: envelope parameters (smoothing widths included); the defaults if omitted.

    Returns:
        ``casadi.Function("case_envelope", inputs, outputs)`` with outputs named after the
        fields of :class:`EnvelopeTerms`.
    """
    settings = config if config is not None else EnvelopeConfig()
    symbols = {name: ca.SX.sym(name) for name in INPUT_NAMES}
    terms = envelope_terms(**symbols, config=settings, ops=CASADI)
    outputs = [getattr(terms, name) for name in EnvelopeTerms.names()]
    return ca.Function(
        "case_envelope",
        [symbols[name] for name in INPUT_NAMES],
        outputs,
        list(INPUT_NAMES),
        list(EnvelopeTerms.names()),
    )
