"""The ``context`` and ``mapping`` sections of the configuration tree.

``context``: where the context comes from (the backend and its settings, in
:mod:`vlm_case.context.backends.config`), how it reaches the controller (period, clocks,
staleness, the safeguard) and the friction estimate that may overrule its mu (its class in
:mod:`vlm_case.estimation.config`). ``mapping``: the tables of Phi (friction per surface,
visibility score per label), see :mod:`vlm_case.context.mapping`.
"""

from __future__ import annotations

from dataclasses import field

from vlm_case.context.backends.config import OpenAIServerConfig, SurrogateConfig, TransformersConfig
from vlm_case.context.labels import RoadSurface
from vlm_case.estimation.config import FrictionEstimateConfig
from vlm_case.validation import ConfigError, count, flag, non_negative, positive, settings, within

BACKEND_NAMES = ("oracle", "surrogate", "classifier", "openai", "transformers")
"""The context backends a configuration may name (built by
:mod:`vlm_case.context.backends.registry`)."""


@settings
class SafeguardConfig:
    """How answers become the context in force: tighten at once, relax after confirmation.

    Attributes:
        enabled: off gives the raw behaviour (every validated answer applies at once).
        relax_confirmations: answers in a row that must agree on a less conservative reading
            of a field group (the surface for mu; weather, time of day and illumination for
            o_f) before it replaces the one in force. 1 relaxes on the first answer.
        relax_min_confidence: each of those answers' confidence in the group must reach this.
        confirm_first_answer: whether the first answer of a run must be confirmed too before
            it relaxes the conservative start. Off by default: the start's conservative
            context is a placeholder, not a reading, and holding it for a period leaves the
            lead out of following range in the paper's constant-lead runs (the ego has no
            speed headroom above a lead at its own target speed). The conservative context a
            stale one gives way to must always be relaxed from with confirmation.
    """

    enabled: bool = flag(True)
    relax_confirmations: int = count(2, 1)
    relax_min_confidence: float = within(0.0, 0.0, 1.0)
    confirm_first_answer: bool = flag(False)


@settings
class ContextConfig:
    """Where the context comes from, and how it reaches the controller.

    Attributes:
        backend: ``classifier`` (the default: the embedded model reads the front camera),
            ``oracle`` (the simulator's truth under the car, no camera), ``surrogate`` (a
            VLM's measured errors and latency, no camera), ``openai`` (a VLM behind an
            OpenAI-compatible server), ``transformers`` (a Qwen3-VL checkpoint in process).
        period_s: a frame is captured and submitted this often (the paper's VLM: 2 s).
        realtime: run the runner on the wall clock (the loop paced in real time), as on a
            vehicle; otherwise the backend's latency is charged on the simulator clock and
            a run is deterministic for its seed.
        staleness_limit_s: a context older than this (from its capture) gives way to the
            most conservative context.
        answer_timeout_s: an answer counts as never given (and a fresh worker takes the
            next frame) when, on the simulator clock, the loop has waited this long (wall
            time) for it once due, or, in real time, this long after its capture.
        oracle_lookahead_m: the truth a request carries (which the oracle answers and the
            surrogate misreads) has the least-grip surface within this distance ahead of
            the car; 0, the default, is the surface under it. A stand-in for a camera
            reader that reports snow as soon as it is in view.
        oracle_latency_s, classifier_latency_s: the latency those backends are charged on
            the simulator clock (the classifier's measured inference time is about 5 ms).
        safeguard: the safeguard on the answers.
        friction_estimate: the friction estimate from the vehicle's dynamics (off unless
            enabled) that clips the context's mu.
        surrogate: the surrogate's accuracies and latency.
        classifier_weights: a classifier weights file; None for the one shipped.
        openai: the ``openai`` backend's server and request settings.
        transformers: the ``transformers`` backend's checkpoint, adapter and decoding.
    """

    backend: str = "classifier"
    period_s: float = positive(2.0)
    realtime: bool = flag(False)
    staleness_limit_s: float = positive(6.0)
    answer_timeout_s: float = positive(30.0)
    oracle_latency_s: float = non_negative(0.0)
    oracle_lookahead_m: float = within(0.0, 0.0, 1000.0)
    classifier_latency_s: float = non_negative(0.02)
    safeguard: SafeguardConfig = field(default_factory=SafeguardConfig)
    friction_estimate: FrictionEstimateConfig = field(default_factory=FrictionEstimateConfig)
    surrogate: SurrogateConfig = field(default_factory=SurrogateConfig)
    classifier_weights: str | None = None
    openai: OpenAIServerConfig = field(default_factory=OpenAIServerConfig)
    transformers: TransformersConfig = field(default_factory=TransformersConfig)

    def __post_init__(self) -> None:
        if self.backend not in BACKEND_NAMES:
            known = ", ".join(sorted(BACKEND_NAMES))
            raise ConfigError(f"backend: unknown context backend {self.backend!r}; known: {known}")


@settings
class FrictionTableConfig:
    """Friction coefficient per road-surface label (paper: 0.8 / 0.4 / 0.2)."""

    dry: float = within(0.8, 0.0, 1.0, low_inclusive=False)
    wet: float = within(0.4, 0.0, 1.0, low_inclusive=False)
    snow: float = within(0.2, 0.0, 1.0, low_inclusive=False)

    def __post_init__(self) -> None:
        if not self.dry >= self.wet >= self.snow:
            raise ConfigError(
                f"friction: expected dry >= wet >= snow, got {self.dry}, {self.wet}, {self.snow}"
            )

    def lookup(self, surface: RoadSurface) -> float:
        """Friction coefficient for a road surface."""
        return float(getattr(self, surface.value))


@settings
class WeatherScoresConfig:
    """Visibility score per weather label."""

    clear: float = within(1.0, 0.0, 1.0)
    heavy_rain: float = within(0.5, 0.0, 1.0)
    dense_fog: float = within(0.5, 0.0, 1.0)


@settings
class TimeOfDayScoresConfig:
    """Visibility score per time-of-day label."""

    day: float = within(1.0, 0.0, 1.0)
    night: float = within(0.5, 0.0, 1.0)


@settings
class IlluminationScoresConfig:
    """Visibility score per illumination-assistance label (used at night only)."""

    none: float = within(0.0, 0.0, 1.0)
    partial: float = within(0.5, 0.0, 1.0)
    strong: float = within(1.0, 0.0, 1.0)


@settings
class MappingConfig:
    """The calibrated tables of Phi."""

    friction: FrictionTableConfig = field(default_factory=FrictionTableConfig)
    weather: WeatherScoresConfig = field(default_factory=WeatherScoresConfig)
    time_of_day: TimeOfDayScoresConfig = field(default_factory=TimeOfDayScoresConfig)
    illumination: IlluminationScoresConfig = field(default_factory=IlluminationScoresConfig)
