"""The mapping Phi from a scene context to the envelope parameters theta = [mu, o_f].

Friction is a table lookup on the road surface (paper Section 3.2, values from the paper);
forward observability is the equal-weight mean of per-field visibility scores, with the
illumination score included at night only (paper Eq. 7), clamped to [0, 1]. The score
values are the project's (docs/design.md, "The mapping Phi"): they reproduce o_f(C2) = 0.5 and
o_f(C3) = 5/6 as the paper states, and order the constant-lead conditions L1 > L3 > L2 > L4 >
L5 as the paper's measured following gaps do. Every table is configuration and validated on
construction.
"""

from __future__ import annotations

from vlm_case.context.config import MappingConfig
from vlm_case.context.labels import ALL_CONTEXTS, SceneContext, TimeOfDay
from vlm_case.envelope.parameters import EnvelopeParameters


def friction_coeff(context: SceneContext, config: MappingConfig) -> float:
    """mu = Phi_mu(c_s): friction coefficient of the reported road surface."""
    return config.friction.lookup(context.road_surface)


def observability(context: SceneContext, config: MappingConfig) -> float:
    """o_f: mean visibility score of the active fields (paper Eq. 7), clamped to [0, 1].

    By day the active fields are weather and time of day; at night illumination assistance
    joins them, because artificial light only matters once daylight is gone.
    """
    scores = [
        float(getattr(config.weather, context.weather.value)),
        float(getattr(config.time_of_day, context.time_of_day.value)),
    ]
    if context.time_of_day is TimeOfDay.NIGHT:
        scores.append(float(getattr(config.illumination, context.illumination_assistance.value)))
    return min(1.0, max(0.0, sum(scores) / len(scores)))


def to_parameters(context: SceneContext, config: MappingConfig | None = None) -> EnvelopeParameters:
    """theta = Phi(c): the envelope parameters implied by a scene context.

    Args:
        context: the validated scene context.
        config: the calibration tables; the defaults when omitted.

    Returns:
        The friction coefficient and forward observability.
    """
    tables = config if config is not None else MappingConfig()
    return EnvelopeParameters(
        friction_coeff=friction_coeff(context, tables),
        observability=observability(context, tables),
    )


def most_conservative_parameters(config: MappingConfig | None = None) -> EnvelopeParameters:
    """The smallest mu and o_f any context can map to (the runner's fallback before an answer)."""
    tables = config if config is not None else MappingConfig()
    thetas = [to_parameters(context, tables) for context in ALL_CONTEXTS]
    return EnvelopeParameters(
        friction_coeff=min(theta.friction_coeff for theta in thetas),
        observability=min(theta.observability for theta in thetas),
    )
