"""The ``road`` section of the configuration tree: the friction the world's surfaces really
have (the physics, apart from the perception mapping Phi)."""

from __future__ import annotations

from dataclasses import dataclass, field

from vlm_case.context.labels import RoadSurface
from vlm_case.validation import require_in_range


@dataclass(frozen=True, slots=True)
class SurfaceFrictionConfig:
    """The true tyre-road friction coefficient of each surface (CARLA's calibration)."""

    dry: float = 0.8
    wet: float = 0.4
    snow: float = 0.2

    def __post_init__(self) -> None:
        for name in ("dry", "wet", "snow"):
            require_in_range(name, getattr(self, name), 0.0, 1.5, low_inclusive=False)

    def of(self, surface: RoadSurface) -> float:
        """The friction coefficient of a surface."""
        return float(getattr(self, surface.value))


@dataclass(frozen=True, slots=True)
class RoadConfig:
    """The world's road: the friction its surfaces really have.

    Attributes:
        friction: true friction per surface (independent of the perception mapping Phi).
    """

    friction: SurfaceFrictionConfig = field(default_factory=SurfaceFrictionConfig)
