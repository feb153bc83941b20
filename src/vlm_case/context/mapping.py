"""The mapping Phi from a scene context to the envelope parameters theta = [mu, o_f].

Friction is a table lookup on the road surface (paper Section 3.2, values from the paper);
forward observability is the equal-weight mean of per-field visibility scores, with the
illumination score included at night only (paper Eq. 7), clamped to [0, 1]. The score
values are the project's (SPEC §2): they reproduce o_f(C2) = 0.5 and o_f(C3) = 5/6 as the
paper states, and order the constant-lead conditions L1 > L3 > L2 > L4 > L5 as the paper's
measured following gaps do. Every table is configuration and validated on construction.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from vlm_case.context.labels import (
    ALL_CONTEXTS,
    RoadSurface,
    SceneContext,
    TimeOfDay,
)
from vlm_case.validation import ConfigError, require_in_range


@dataclass(frozen=True, slots=True)
class EnvelopeParameters:
    """theta = [mu, o_f]: what the vehicle can do and what it can know (paper Eq. 3).

    Attributes:
        friction_coeff: tyre-road friction coefficient mu, in (0, 1].
        observability: forward observability o_f, in [0, 1] (1 = ideal perception).
    """

    friction_coeff: float
    observability: float

    def __post_init__(self) -> None:
        require_in_range("friction_coeff", self.friction_coeff, 0.0, 1.0, low_inclusive=False)
        require_in_range("observability", self.observability, 0.0, 1.0)


NOMINAL_PARAMETERS = EnvelopeParameters(friction_coeff=0.8, observability=1.0)
"""Good conditions (dry, clear day): the values the Fixed-Envelope baseline freezes."""


@dataclass(frozen=True, slots=True)
class FrictionTable:
    """Friction coefficient per road-surface label (paper: 0.8 / 0.4 / 0.2)."""

    dry: float = 0.8
    wet: float = 0.4
    snow: float = 0.2

    def __post_init__(self) -> None:
        for name in ("dry", "wet", "snow"):
            require_in_range(name, getattr(self, name), 0.0, 1.0, low_inclusive=False)
        if not self.dry >= self.wet >= self.snow:
            raise ConfigError(
                f"friction: expected dry >= wet >= snow, got {self.dry}, {self.wet}, {self.snow}"
            )

    def lookup(self, surface: RoadSurface) -> float:
        """Friction coefficient for a road surface."""
        return float(getattr(self, surface.value))


@dataclass(frozen=True, slots=True)
class WeatherScores:
    """Visibility score per weather label."""

    clear: float = 1.0
    heavy_rain: float = 0.5
    dense_fog: float = 0.5

    def __post_init__(self) -> None:
        _check_scores(self, ("clear", "heavy_rain", "dense_fog"))


@dataclass(frozen=True, slots=True)
class TimeOfDayScores:
    """Visibility score per time-of-day label."""

    day: float = 1.0
    night: float = 0.5

    def __post_init__(self) -> None:
        _check_scores(self, ("day", "night"))


@dataclass(frozen=True, slots=True)
class IlluminationScores:
    """Visibility score per illumination-assistance label (used at night only)."""

    none: float = 0.0
    partial: float = 0.5
    strong: float = 1.0

    def __post_init__(self) -> None:
        _check_scores(self, ("none", "partial", "strong"))


def _check_scores(table: object, names: tuple[str, ...]) -> None:
    for name in names:
        require_in_range(name, getattr(table, name), 0.0, 1.0)


@dataclass(frozen=True, slots=True)
class MappingConfig:
    """The calibrated tables of Phi."""

    friction: FrictionTable = field(default_factory=FrictionTable)
    weather: WeatherScores = field(default_factory=WeatherScores)
    time_of_day: TimeOfDayScores = field(default_factory=TimeOfDayScores)
    illumination: IlluminationScores = field(default_factory=IlluminationScores)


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
        config: the calibration tables; the defaults of SPEC §2 when omitted.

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
