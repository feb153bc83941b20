"""Scene context: labels, the instruction prompt, the strict answer parser and the mapping Phi."""

from vlm_case.context.config import (
    FrictionTableConfig,
    IlluminationScoresConfig,
    MappingConfig,
    TimeOfDayScoresConfig,
    WeatherScoresConfig,
)
from vlm_case.context.labels import (
    FIELD_TYPES,
    IlluminationAssistance,
    RoadSurface,
    SceneContext,
    TimeOfDay,
    Weather,
)
from vlm_case.context.mapping import most_conservative_parameters, to_parameters
from vlm_case.context.parser import ContextParseError, ParseErrorKind, parse_context
from vlm_case.context.prompt import CONTEXT_PROMPT, DEFAULT_PROMPT, ContextPrompt
from vlm_case.envelope.parameters import NOMINAL_PARAMETERS, EnvelopeParameters

__all__ = [
    "CONTEXT_PROMPT",
    "DEFAULT_PROMPT",
    "FIELD_TYPES",
    "NOMINAL_PARAMETERS",
    "ContextParseError",
    "ContextPrompt",
    "EnvelopeParameters",
    "FrictionTableConfig",
    "IlluminationAssistance",
    "IlluminationScoresConfig",
    "MappingConfig",
    "ParseErrorKind",
    "RoadSurface",
    "SceneContext",
    "TimeOfDay",
    "TimeOfDayScoresConfig",
    "Weather",
    "WeatherScoresConfig",
    "most_conservative_parameters",
    "parse_context",
    "to_parameters",
]
